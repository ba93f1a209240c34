"""Read and write CALVIN's on-disk dataset format.

A dataset root holds two split directories, ``training/`` and ``validation/``;
each split holds one ``episode_%07d.npz`` per control step (frame ids are
global within the split) plus the metadata files ``ep_start_end_ids.npy``
(inclusive ``[start, end]`` per recorded episode), ``scene_info.npy`` (a
pickled ``{scene: [start, end]}`` dict) and
``lang_annotations/auto_lang_ann.npy`` (a pickled annotation dict).

The pickled ``.npy`` files are loaded with :func:`load_npy`, which never runs
arbitrary pickles: only the handful of globals numpy arrays need are admitted.
Frames are written uncompressed (``np.savez``): for 64x64 images that is about
2.5x faster to write and ~15% faster to read than ``np.savez_compressed``.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, Self

import numpy as np

from mowm.data.formats import CALVIN_LAYOUT, DATASETS, split_dir
from mowm.data.safe_npy import DatasetError, load_npy, load_pickled_dict
from mowm.io import atomic_dir

__all__ = ["DatasetError", "load_npy", "load_pickled_dict", "CalvinSplit", "CalvinWriter",
           "open_split", "is_complete", "atomic_dir", "check_frame", "frame_name"]

SPLITS: tuple[str, ...] = ("training", "validation")
EP_FILE = "ep_start_end_ids.npy"
SCENE_FILE = "scene_info.npy"
LANG_FILE = "lang_annotations/auto_lang_ann.npy"
METADATA_FILES: tuple[str, ...] = (EP_FILE, SCENE_FILE, LANG_FILE)

ROBOT_OBS_DIM = 15
SCENE_OBS_DIM = 24
#: ``robot_obs`` layout (15,); single values are width-1 slices.
ROBOT_OBS: Mapping[str, slice] = MappingProxyType({
    "tcp_pos": slice(0, 3), "tcp_orn": slice(3, 6),
    "gripper_opening_width": slice(6, 7), "arm_joint_states": slice(7, 14),
    "gripper_action": slice(14, 15),
})
#: ``scene_obs`` layout (24,); blocks are position (3) + euler angles (3).
SCENE_OBS: Mapping[str, slice] = MappingProxyType({
    "sliding_door": slice(0, 1), "drawer": slice(1, 2), "button": slice(2, 3),
    "switch": slice(3, 4), "lightbulb": slice(4, 5), "green_light": slice(5, 6),
    "red_block": slice(6, 12), "blue_block": slice(12, 18),
    "pink_block": slice(18, 24),
})
#: Fixed shapes of the required vector keys of a frame.
VECTOR_SHAPES: Mapping[str, tuple[int, ...]] = MappingProxyType({
    "actions": (7,), "rel_actions": (7,),
    "robot_obs": (ROBOT_OBS_DIM,), "scene_obs": (SCENE_OBS_DIM,),
})
IMAGE_KEYS: tuple[str, ...] = ("rgb_static", "rgb_gripper")
REQUIRED_KEYS: tuple[str, ...] = (*VECTOR_SHAPES, "rgb_static")


def frame_name(idx: int) -> str:
    """File name of frame ``idx`` (``episode_%07d.npz``)."""
    if idx < 0:
        raise ValueError(f"frame index must be >= 0, got {idx}")
    return f"episode_{idx:07d}.npz"


# ------------------------------------------------------------------- checking
def check_frame(arrays: Mapping[str, np.ndarray], path: str | os.PathLike[str],
                present: Sequence[str] | None = None) -> None:
    """Check a frame's schema; ``present`` lists the keys stored (default: ``arrays``).

    Required keys must be present; known keys among ``arrays`` must have the
    CALVIN shape/dtype and (vectors) finite values; unknown extra keys are tolerated.
    """
    names = set(arrays if present is None else present)
    missing = [k for k in REQUIRED_KEYS if k not in names]
    if missing:
        raise DatasetError(path, f"frame lacks required keys {missing}")
    for key, arr in arrays.items():
        if key in VECTOR_SHAPES:
            if arr.shape != VECTOR_SHAPES[key] or arr.dtype.kind != "f":
                raise DatasetError(path, f"{key} has {arr.dtype}{arr.shape}, "
                                         f"expected float {VECTOR_SHAPES[key]}")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DatasetError(path, f"{key} has {bad.size} non-finite value(s) (first at "
                                         f"index {int(bad[0])}: {arr.flat[bad[0]]})")
        elif key in IMAGE_KEYS and (arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8):
            raise DatasetError(path, f"{key} has {arr.dtype}{arr.shape}, expected uint8 (H,W,3)")


def _check_episodes(eps: np.ndarray, path: Path) -> np.ndarray:
    """Validate an (N,2) inclusive episode array; return it as int64."""
    if eps.ndim != 2 or eps.shape[1] != 2 or eps.dtype.kind not in "iu":
        raise DatasetError(path, f"expected an (N,2) int array, got {eps.dtype}{eps.shape}")
    eps = eps.astype(np.int64)
    if (eps < 0).any() or (eps[:, 0] > eps[:, 1]).any():
        raise DatasetError(path, "episode ranges must be non-negative with start <= end")
    s = eps[np.argsort(eps[:, 0], kind="stable")]
    if (s[1:, 0] <= s[:-1, 1]).any():
        raise DatasetError(path, "episode ranges overlap")
    return eps


def _check_scene_info(info: Any, path: Path) -> dict[str, list[int]]:
    """Validate ``{scene: [start, end]}``; return it with python ints."""
    if not isinstance(info, Mapping):
        raise DatasetError(path, f"scene_info must be a dict, got {type(info).__name__}")
    out: dict[str, list[int]] = {}
    for name, rng in info.items():
        try:
            start, end = (int(v) for v in rng)
        except (TypeError, ValueError):
            raise DatasetError(path, f"scene {name!r} range {rng!r} is not [start, end]") from None
        if not isinstance(name, str) or start < 0 or start > end:
            raise DatasetError(path, f"scene {name!r} has invalid range [{start}, {end}]")
        out[name] = [start, end]
    return out


def _check_lang(lang: Any, path: Path, eps: np.ndarray | None = None) -> None:
    """Check the annotation dict's structure and, given ``eps``, its windows."""
    try:
        indx, ann = lang["info"]["indx"], lang["language"]["ann"]
        task, emb = lang["language"]["task"], lang["language"]["emb"]
        lens = (len(ann), len(task), len(indx))
        win = np.asarray(indx, dtype=np.int64).reshape(-1, 2)
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(path, f"malformed annotation dict ({e!r})") from None
    if not (lens[0] == lens[1] == lens[2] == len(win)):
        raise DatasetError(path, f"len(ann), len(task), len(indx) = {lens} differ "
                                 "(or indx is not a list of (start, end))")
    if not isinstance(emb, np.ndarray) or emb.ndim != 3 or emb.shape[:2] != (len(ann), 1):
        shape = getattr(emb, "shape", type(emb).__name__)
        raise DatasetError(path, f"emb has shape {shape}, expected ({len(ann)}, 1, D)")
    if (win[:, 0] > win[:, 1]).any():
        raise DatasetError(path, "annotation window with start > end")
    if eps is not None and len(win):
        order = np.argsort(eps[:, 0])
        starts, ends = eps[order, 0], eps[order, 1]
        j = np.searchsorted(starts, win[:, 0], side="right") - 1
        bad = (j < 0) | (win[:, 1] > ends[np.maximum(j, 0)])
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DatasetError(path, f"annotation {k} window {tuple(win[k])} is not within "
                                     f"one episode of {EP_FILE}")


# -------------------------------------------------------------------- reading
class CalvinSplit:
    """Read access to one split directory (e.g. ``<root>/training``)."""

    layout = CALVIN_LAYOUT  # robot_obs 15, scene_obs 24, 7-d rel_actions, the absolute target

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise DatasetError(self.path, "split directory is missing")

    def __repr__(self) -> str:
        return f"CalvinSplit({str(self.path)!r})"

    def frame_path(self, idx: int) -> Path:
        """Path of frame ``idx``."""
        return self.path / frame_name(idx)

    @cached_property
    def ep_start_end_ids(self) -> np.ndarray:
        """(N,2) int64 inclusive ``[start, end]`` frame ids per episode."""
        path = self.path / EP_FILE
        return _check_episodes(load_npy(path), path)

    @cached_property
    def scene_info(self) -> dict[str, list[int]]:
        """``{scene name: [start, end]}``."""
        path = self.path / SCENE_FILE
        return _check_scene_info(load_pickled_dict(path), path)

    @cached_property
    def lang(self) -> dict[str, Any]:
        """The language annotation dict (structure-checked)."""
        path = self.path / LANG_FILE
        lang = load_pickled_dict(path)
        _check_lang(lang, path)
        return lang

    def frame(self, idx: int, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Load frame ``idx`` (all keys, or ``keys``) with a schema check."""
        path = self.frame_path(idx)
        try:
            npz = np.load(path, allow_pickle=False)
            if not isinstance(npz, np.lib.npyio.NpzFile):
                raise DatasetError(path, "not an npz archive")
            with npz:
                names = list(npz.files)
                wanted = names if keys is None else list(keys)
                unknown = [k for k in wanted if k not in names]
                if unknown:
                    raise DatasetError(path, f"frame lacks requested keys {unknown}")
                arrays = {k: npz[k] for k in wanted}
        except DatasetError:
            raise
        except FileNotFoundError:
            raise DatasetError(path, "frame file is missing") from None
        except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error) as e:
            raise DatasetError(path, f"corrupt frame file ({type(e).__name__}: {e})") from e
        check_frame(arrays, path, present=names)
        return arrays

    def frames(self, start: int, end: int,
               keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Stack frames ``start..end`` (inclusive, like CALVIN) per key.

        ``keys`` defaults to the keys of frame ``start``; every frame must have them.
        """
        if end < start:
            raise ValueError(f"end {end} < start {start}")
        first = self.frame(start, keys)
        stacks = {k: [v] for k, v in first.items()}
        for i in range(start + 1, end + 1):
            for k, v in self.frame(i, list(stacks)).items():
                stacks[k].append(v)
        out = {}
        for k, v in stacks.items():
            try:
                out[k] = np.stack(v)
            except ValueError:
                raise DatasetError(self.path, f"frames {start}..{end}: {k} shapes differ") from None
        return out

    def validate(self, sample: int | None = None, seed: int = 0) -> int:
        """Check metadata consistency and the schema of all (or ``sample``) frames.

        Returns the number of frames checked; raises :class:`DatasetError`.
        """
        eps = self.ep_start_end_ids
        self.scene_info  # noqa: B018 - loading checks it
        _check_lang(self.lang, self.path / LANG_FILE, eps)
        ids = np.concatenate([np.arange(a, b + 1) for a, b in eps] or [np.zeros(0, np.int64)])
        if sample is not None and sample < len(ids):
            ids = np.sort(np.random.default_rng(seed).choice(ids, size=sample, replace=False))
        image_shapes: dict[str, tuple[int, ...]] = {}
        for i in ids:
            for key, arr in self.frame(int(i)).items():
                if key in IMAGE_KEYS and image_shapes.setdefault(key, arr.shape) != arr.shape:
                    raise DatasetError(self.frame_path(int(i)), f"{key} shape {arr.shape} differs "
                                                                f"from {image_shapes[key]}")
        return len(ids)


@DATASETS.register("calvin")
def open_split(root: str | os.PathLike[str], split: str) -> CalvinSplit:
    """Open ``<root>/<split>``; :class:`DatasetError` if it is missing."""
    return CalvinSplit(split_dir(root, split))



def is_complete(root: str | os.PathLike[str]) -> bool:
    """Whether ``root`` has both splits with all metadata and episode end frames."""
    try:
        for split in SPLITS:
            sp = Path(root) / split
            if not all((sp / name).is_file() for name in METADATA_FILES):
                return False
            eps = CalvinSplit(sp).ep_start_end_ids
            if not all(sp.joinpath(frame_name(int(i))).is_file() for i in eps.ravel()):
                return False
    except DatasetError:
        return False
    return True


# -------------------------------------------------------------------- writing
class CalvinWriter:
    """Write one split directory; use as a context manager and call :meth:`commit`.

    Leaving the ``with`` block cleanly without :meth:`commit` raises, since
    the split would lack its metadata.
    """

    def __init__(self, split_dir: str | os.PathLike[str], *, compress: bool = False) -> None:
        self.path = Path(split_dir)
        self.compress = compress
        self.committed = False
        self._written: set[int] = set()

    def __enter__(self) -> Self:
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None and not self.committed:
            raise DatasetError(self.path, "CalvinWriter closed without commit()")

    def write_frame(self, idx: int, **arrays: Any) -> Path:
        """Write frame ``idx`` as ``episode_%07d.npz`` after a schema check."""
        path = self.path / frame_name(idx)
        data = {k: np.asarray(v) for k, v in arrays.items()}
        check_frame(data, path)
        (np.savez_compressed if self.compress else np.savez)(path, **data)
        self._written.add(int(idx))
        return path

    def commit(self, ep_start_end_ids: Any, scene_info: Mapping[str, Sequence[int]],
               lang: Mapping[str, Any]) -> None:
        """Write the split metadata after checking it against the frames."""
        eps = _check_episodes(np.asarray(ep_start_end_ids), self.path / EP_FILE)
        missing = [i for a, b in eps for i in range(a, b + 1)
                   if i not in self._written and not (self.path / frame_name(int(i))).is_file()]
        if missing:
            raise DatasetError(self.path, f"{len(missing)} frames of {EP_FILE} are not written "
                                          f"(first: {frame_name(int(missing[0]))})")
        scenes = _check_scene_info(scene_info, self.path / SCENE_FILE)
        lang_path = self.path / LANG_FILE
        try:
            language = dict(lang["language"])
            language.update(ann=[str(a) for a in language["ann"]],
                            task=[str(t) for t in language["task"]],
                            emb=np.asarray(language["emb"], dtype=np.float32))
            info = dict(lang["info"])
            info.update(episodes=list(info.get("episodes", [])),
                        indx=[(int(s), int(e)) for s, e in info["indx"]])
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(lang_path, f"malformed annotation dict ({e!r})") from None
        ann = {**lang, "info": info, "language": language}
        _check_lang(ann, lang_path, eps)
        np.save(self.path / EP_FILE, eps, allow_pickle=False)
        np.save(self.path / SCENE_FILE, np.array(scenes, dtype=object), allow_pickle=True)
        lang_path.parent.mkdir(exist_ok=True)
        np.save(lang_path, np.array(ann, dtype=object), allow_pickle=True)
        load_pickled_dict(self.path / SCENE_FILE)  # the safe reader must accept what we wrote
        load_pickled_dict(lang_path)
        self.committed = True


