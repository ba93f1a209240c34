"""The dataset formats the pipeline reads, by name (``data.format``): one module per format.

A format is a function ``open_split(root, split) -> Split`` registered in :data:`DATASETS`.
What ``mowm preprocess`` (:mod:`mowm.data.clips`) needs of a split:

* ``path`` (a :class:`~pathlib.Path`; its name is the split's);
* ``ep_start_end_ids``: [N, 2] inclusive frame ranges of the episodes;
* ``lang``: CALVIN's annotation dict (``info.indx`` windows, ``language.ann`` / ``task``);
* ``frame(idx, keys)``: the arrays of one frame (``rgb_static`` [H, W, 3] uint8, ``robot_obs``
  [15], ``scene_obs`` [24], ``rel_actions`` [7]) and ``frame_path(idx)``, the file an error
  names.

Today: ``calvin`` (CALVIN's own layout, which ``mowm generate-sim-data`` writes too:
:mod:`mowm.data.calvin`). A new format (the AgileX HDF5 episodes, issue 17) is one module that
registers its ``open_split`` here and is listed in :data:`FORMAT_MODULES`.
"""

from __future__ import annotations

import os
from typing import Any, Protocol

from mowm.registry import Registry, import_plugins


class OpenSplit(Protocol):
    def __call__(self, root: str | os.PathLike[str], split: str) -> Any: ...


DATASETS: Registry[OpenSplit] = Registry("dataset format")
FORMAT_MODULES: tuple[str, ...] = ("mowm.data.calvin",)


def open_dataset_split(fmt: str, root: str | os.PathLike[str], split: str) -> Any:
    """Split ``split`` of the dataset at ``root`` in the format ``fmt`` (``data.format``)."""
    import_plugins(FORMAT_MODULES, "dataset format")
    return DATASETS.get(fmt)(root, split)


__all__ = ["DATASETS", "FORMAT_MODULES", "OpenSplit", "open_dataset_split"]
