"""The dataset formats the pipeline reads, by name (``data.format``): one module per format.

A format is a function ``open_split(root, split) -> Split`` registered in :data:`DATASETS`.
What ``mowm preprocess`` (:mod:`mowm.data.clips`) needs of a split:

* ``path`` (a :class:`~pathlib.Path`; its name is the split's);
* ``ep_start_end_ids``: [N, 2] inclusive frame ranges of the episodes;
* ``lang``: CALVIN's annotation dict (``info.indx`` windows, ``language.ann`` / ``task``);
* ``scene_info``: ``{scene name: [start, end]}`` (empty where the format has no scenes);
* ``layout``: a :class:`FrameLayout`, what the frames hold and how wide;
* ``frame(idx, keys)``: the arrays of one frame (``rgb_static`` [H, W, 3] uint8, ``robot_obs``,
  ``scene_obs``, the layout's action and target keys) and ``frame_path(idx)``, the file an
  error names.

Registered: ``calvin`` (CALVIN's own layout, which ``mowm generate-sim-data`` writes too:
:mod:`mowm.data.calvin`) and ``agilex`` (ACT-style HDF5 episodes of a dual-arm AgileX rig:
:mod:`mowm.data.agilex`). A new format is one module that registers its ``open_split`` here
and is listed in :data:`FORMAT_MODULES`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from mowm.data.safe_npy import DatasetError
from mowm.registry import Registry, import_plugins


class OpenSplit(Protocol):
    def __call__(self, root: str | os.PathLike[str], split: str) -> Any: ...


@dataclass(frozen=True)
class FrameLayout:
    """What a format's frames hold, as the clips (:mod:`mowm.data.clips`) store them.

    ``robot_obs`` / ``scene_obs``: the widths of the proprioceptive and the privileged scene
    vector (0: the format has none); ``action_key`` / ``action_dim``: the frame key and width of
    the policy's action label; ``target_key`` / ``target_dim``: the frame key of the commanded
    absolute target and how many of its leading values ``target_obs`` keeps (the previous
    frame's target; ``robot_obs[:target_dim]`` at an episode's first frame);
    ``absolute_actions``: whether the action label is an absolute target (repeating the last
    one holds the robot still: ``clips.episode_end: hold`` needs it); ``gripper_obs``: the
    ``robot_obs`` indices of the finger openings (:mod:`mowm.data.idle`).
    """

    robot_obs: int
    scene_obs: int
    action_key: str
    action_dim: int
    target_key: str
    target_dim: int
    absolute_actions: bool = False
    gripper_obs: tuple[int, ...] = ()


CALVIN_LAYOUT = FrameLayout(robot_obs=15, scene_obs=24, action_key="rel_actions", action_dim=7,
                            target_key="actions", target_dim=6, gripper_obs=(6,))
"""CALVIN: robot_obs (15), scene_obs (24), 7-d relative actions, the absolute TCP target, the
gripper width at robot_obs[6]."""

DATASETS: Registry[OpenSplit] = Registry("dataset format")
FORMAT_MODULES: tuple[str, ...] = ("mowm.data.calvin", "mowm.data.agilex")


def split_dir(root: str | os.PathLike[str], split: str) -> Path:
    """``<root>/<split>``, a directory; :class:`DatasetError` naming it if it is missing."""
    path = Path(root) / split
    if not path.is_dir():
        raise DatasetError(path, f"split directory {split!r} is missing from dataset root")
    return path


def open_dataset_split(fmt: str, root: str | os.PathLike[str], split: str) -> Any:
    """Split ``split`` of the dataset at ``root`` in the format ``fmt`` (``data.format``)."""
    import_plugins(FORMAT_MODULES, "dataset format")
    return DATASETS.get(fmt)(root, split)


__all__ = ["CALVIN_LAYOUT", "DATASETS", "FORMAT_MODULES", "FrameLayout", "OpenSplit",
           "open_dataset_split", "split_dir"]
