"""The evaluation chains: one shared, saved list of (initial state, tasks) per setting.

Every policy of a scene is scored on the same chains: they are sampled once with
:func:`mowm.sim.sequences.sample_sequences` and saved as JSON under ``results/sequences/``;
later runs load that file. The physical initial state of chain ``i`` is drawn from
``numpy.random.default_rng([seed, i])``, so it does not depend on which worker runs the chain.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mowm.paths import SEQUENCES
from mowm.sim.scenes import Layout
from mowm.sim.sequence_files import load_sequences, save_sequences
from mowm.sim.sequences import sample_sequences
from mowm.sim.states import scene_obs_for_state

SEQUENCES_DIR = SEQUENCES  # mowm.paths
DEFAULT_CHAIN_LENGTH = 5

Chain = tuple[dict[str, Any], tuple[str, ...]]


def sequences_path(scene: str, num: int, seed: int, chain_length: int = DEFAULT_CHAIN_LENGTH,
                   root: str | os.PathLike[str] = SEQUENCES_DIR) -> Path:
    """``<root>/<scene>_n<num>_seed<seed>.json`` (``_len<L>`` is appended for chains not 5 long)."""
    suffix = "" if chain_length == DEFAULT_CHAIN_LENGTH else f"_len{chain_length}"
    return Path(root) / f"{scene}_n{num}_seed{seed}{suffix}.json"


def get_chains(scene: str, num: int, seed: int, chain_length: int = DEFAULT_CHAIN_LENGTH,
               root: str | os.PathLike[str] = SEQUENCES_DIR) -> tuple[Path, list[Chain]]:
    """Load the shared chains of this setting, sampling and saving them on first use.

    Raises:
        ValueError: if an existing file does not hold ``num`` chains of ``chain_length`` tasks.
    """
    path = sequences_path(scene, num, seed, chain_length, root)
    if path.is_file():
        chains = load_sequences(path)
        if len(chains) != num or any(len(t) != chain_length for _, t in chains):
            raise ValueError(f"{path}: expected {num} chains of {chain_length} tasks; "
                             "delete it to resample")
    else:
        chains = sample_sequences(num, seed, chain_length)
        save_sequences(path, chains)
    return path, [(dict(s), tuple(t)) for s, t in chains]


def initial_scene_obs(state: Mapping[str, Any], layout: Layout, seed: int,
                      index: int) -> np.ndarray:
    """The physical ``scene_obs`` of chain ``index``'s symbolic initial state."""
    return scene_obs_for_state(state, layout, np.random.default_rng([seed, index]))
