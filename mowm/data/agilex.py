"""Read and write the AgileX (ACT-style) HDF5 episodes: the paper's dual-arm platform (4.1).

AgileX's data tools (as ACT / ALOHA's) write one HDF5 file per episode. A dataset root holds
two split folders, ``training/`` and ``validation/``, each with ``*.hdf5`` episodes (read in
natural name order: ``episode_2`` before ``episode_10``). Per file, with ``T`` control steps:

* ``/observations/qpos`` ``(T, 14)`` float: the joint angles, one arm after the other (6 joints
  then the gripper, left arm first); ``/observations/qvel`` and ``/observations/effort``
  ``(T, 14)`` float are checked when present;
* ``/observations/images/{cam_high, cam_left_wrist, cam_right_wrist}``: ``(T, H, W, 3)`` uint8,
  or, in files whose root attribute ``compress`` is true, ``(T, L)`` uint8 rows of JPEG/PNG
  bytes zero-padded to a common length (decoded with OpenCV);
* ``/action`` ``(T, 14)`` float: the commanded joint targets (the policy's action label).

The task text: the file's root attribute ``instruction`` if it has one, else the first line of
``instruction.txt`` in the split folder, else in the dataset root (one task per dataset, as the
paper's cloth fold; the task name is the attribute ``task`` or the text itself).

:func:`open_split` checks every file of a split when it opens it (structure, shapes, dtypes,
camera names, equal lengths, finite joint values; a truncated or foreign file) and raises one
:class:`~mowm.data.safe_npy.DatasetError` naming the file and what is wrong. Frames are read
lazily, one time step at a time. Frame ids are global within the split (episodes back to back),
so the split looks to :mod:`mowm.data.clips` as a CALVIN split does: one annotated window per
episode, its whole length. Its :data:`LAYOUT`: ``robot_obs`` = qpos (14), no ``scene_obs``, the
action label and the commanded target are both ``/action`` (absolute joint targets).
"""

from __future__ import annotations

import os
import re
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mowm.data.formats import DATASETS, FrameLayout, split_dir
from mowm.data.safe_npy import DatasetError

CAMERAS: tuple[str, ...] = ("cam_high", "cam_left_wrist", "cam_right_wrist")
JOINTS = 14  # 2 arms x (6 joints + gripper), left arm first
QPOS, QVEL, EFFORT, ACTION = "observations/qpos", "observations/qvel", "observations/effort", \
    "action"
IMAGES = "observations/images"
INSTRUCTION_FILE = "instruction.txt"
#: frame key -> the camera it reads
FRAME_CAMERAS: Mapping[str, str] = {"rgb_static": "cam_high", "rgb_left_wrist": "cam_left_wrist",
                                    "rgb_right_wrist": "cam_right_wrist"}
LAYOUT = FrameLayout(robot_obs=JOINTS, scene_obs=0, action_key="action", action_dim=JOINTS,
                     target_key="action", target_dim=JOINTS, absolute_actions=True,
                     gripper_obs=(6, 13))
_OPEN_FILES = 4  # h5py handles kept open per split (episodes are read in order)


def _natural_key(path: Path) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def _h5py() -> Any:
    import h5py

    return h5py


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _vector(f: Any, key: str, path: Path, length: int | None, required: bool) -> int | None:
    """Check ``(T, 14)`` float ``key`` of open file ``f`` (finite); returns T."""
    if key not in f:
        if required:
            raise DatasetError(path, f"lacks /{key} (the AgileX layout: mowm.data.agilex)")
        return length
    ds = f[key]
    if ds.ndim != 2 or ds.shape[1] != JOINTS or ds.dtype.kind != "f":
        raise DatasetError(path, f"/{key} has {ds.dtype}{ds.shape}, expected float (T, {JOINTS})"
                                 " (2 arms x 6 joints + gripper)")
    if length is not None and ds.shape[0] != length:
        raise DatasetError(path, f"/{key} has {ds.shape[0]} steps where /{QPOS} has {length}")
    values = ds[()]
    bad = np.argwhere(~np.isfinite(values))
    if len(bad):
        t, j = (int(x) for x in bad[0])
        raise DatasetError(path, f"/{key} has {len(bad)} non-finite value(s) (first at step {t}, "
                                 f"joint {j}: {values[t, j]})")
    return int(ds.shape[0])


def check_episode(f: Any, path: Path) -> dict[str, Any]:
    """Validate one open episode file; returns ``{"length", "compress", "image_shape"}``."""
    steps = _vector(f, QPOS, path, None, True)
    _vector(f, ACTION, path, steps, True)
    for key in (QVEL, EFFORT):
        _vector(f, key, path, steps, False)
    if steps == 0:
        raise DatasetError(path, "the episode has no steps")
    compress = bool(f.attrs.get("compress", False))
    if IMAGES not in f:
        raise DatasetError(path, f"lacks /{IMAGES} (cameras {list(CAMERAS)})")
    missing = [c for c in CAMERAS if c not in f[IMAGES]]
    if missing:
        raise DatasetError(path, f"lacks camera(s) {missing} under /{IMAGES} (has "
                                 f"{sorted(f[IMAGES])}; expected {list(CAMERAS)})")
    shapes = {}
    for cam in CAMERAS:
        ds = f[f"{IMAGES}/{cam}"]
        ok = ds.dtype == np.uint8 and (ds.ndim == 2 if compress else
                                       ds.ndim == 4 and ds.shape[3] == 3)
        if not ok:
            want = "(T, L) uint8 encoded rows (compress=True)" if compress else "(T, H, W, 3) uint8"
            raise DatasetError(path, f"/{IMAGES}/{cam} has {ds.dtype}{ds.shape}, expected {want}")
        if ds.shape[0] != steps:
            raise DatasetError(path, f"/{IMAGES}/{cam} has {ds.shape[0]} frames where /{QPOS} "
                                     f"has {steps} steps")
        shapes[cam] = tuple(ds.shape[1:])
    return {"length": steps, "compress": compress, "image_shape": shapes}


class AgilexSplit:
    """Read access to one split folder of AgileX HDF5 episodes (see the module docstring)."""

    layout = LAYOUT

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.scene_info: dict[str, list[int]] = {}  # one table, no CALVIN scenes
        if not self.path.is_dir():
            raise DatasetError(self.path, "split directory is missing")
        self.files = sorted(self.path.glob("*.hdf5"), key=_natural_key)
        if not self.files:
            raise DatasetError(self.path, "holds no *.hdf5 episode")
        self._handles: OrderedDict[int, Any] = OrderedDict()
        self.episodes, texts = [], []
        for p in self.files:
            with self._open_file(p) as f:
                self.episodes.append(check_episode(f, p))
                texts.append((self._instruction(f, p), _text(f.attrs["task"])
                              if "task" in f.attrs else None))
        lengths = np.array([e["length"] for e in self.episodes], np.int64)
        ends = np.cumsum(lengths) - 1
        self.ep_start_end_ids = np.stack([ends - lengths + 1, ends], axis=1)
        self.lang = {"info": {"indx": [tuple(int(v) for v in r) for r in self.ep_start_end_ids]},
                     "language": {"ann": [t for t, _ in texts],
                                  "task": [task or t for t, task in texts]}}

    def __repr__(self) -> str:
        return f"AgilexSplit({str(self.path)!r}, {len(self.files)} episodes)"

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_handles": OrderedDict()}

    def _open_file(self, path: Path) -> Any:
        try:
            return _h5py().File(path, "r")
        except OSError as e:  # truncated, not HDF5, unreadable
            raise DatasetError(path, f"not a readable HDF5 file (h5py: {e}); a truncated copy? "
                                     "copy it again") from None

    def _instruction(self, f: Any, path: Path) -> str:
        if "instruction" in f.attrs:
            return _text(f.attrs["instruction"]).strip()
        for d in (self.path, self.path.parent):
            if (d / INSTRUCTION_FILE).is_file():
                lines = (d / INSTRUCTION_FILE).read_text().strip().splitlines()
                if lines and lines[0].strip():
                    return lines[0].strip()
                raise DatasetError(d / INSTRUCTION_FILE,
                                   "is empty: its first line is the task text")
        raise DatasetError(path, f"has no task text: give the file a root attribute 'instruction' "
                                 f"or write it to {self.path / INSTRUCTION_FILE}")

    def _locate(self, idx: int) -> tuple[int, int]:
        ep = int(np.searchsorted(self.ep_start_end_ids[:, 1], idx))
        if idx < 0 or ep >= len(self.files):
            raise DatasetError(self.path, f"frame {idx} is outside the split's "
                                          f"{int(self.ep_start_end_ids[-1, 1]) + 1} frames")
        return ep, idx - int(self.ep_start_end_ids[ep, 0])

    def _file(self, ep: int) -> Any:
        if ep in self._handles:
            self._handles.move_to_end(ep)
            return self._handles[ep]
        while len(self._handles) >= _OPEN_FILES:
            self._handles.popitem(last=False)[1].close()
        self._handles[ep] = self._open_file(self.files[ep])
        return self._handles[ep]

    def frame_path(self, idx: int) -> Path:
        """The episode file that holds frame ``idx``."""
        return self.files[self._locate(idx)[0]]

    def frame(self, idx: int, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """The arrays of frame ``idx``: ``rgb_static`` / ``rgb_left_wrist`` /
        ``rgb_right_wrist`` [H, W, 3] uint8, ``robot_obs`` (qpos) and ``action`` float [14],
        ``scene_obs`` [0]."""
        ep, t = self._locate(idx)
        f, path = self._file(ep), self.files[ep]
        wanted = list(keys) if keys is not None else [*FRAME_CAMERAS, "robot_obs", "action"]
        out: dict[str, np.ndarray] = {}
        try:
            for key in wanted:
                if key in FRAME_CAMERAS:
                    out[key] = self._image(f, path, FRAME_CAMERAS[key], t,
                                           self.episodes[ep]["compress"])
                elif key == "robot_obs":
                    out[key] = np.asarray(f[QPOS][t], np.float64)
                elif key == "action":
                    out[key] = np.asarray(f[ACTION][t], np.float64)
                elif key == "scene_obs":
                    out[key] = np.zeros(0, np.float64)
                else:
                    raise DatasetError(path, f"an AgileX frame has no {key!r} (it has "
                                             f"{[*FRAME_CAMERAS, 'robot_obs', 'action']})")
        except OSError as e:
            raise DatasetError(path, f"step {t} unreadable (h5py: {e})") from None
        return out

    @staticmethod
    def _image(f: Any, path: Path, cam: str, t: int, compress: bool) -> np.ndarray:
        raw = np.asarray(f[f"{IMAGES}/{cam}"][t])
        if not compress:
            return raw
        import cv2

        img = cv2.imdecode(raw, cv2.IMREAD_COLOR)
        if img is None:
            raise DatasetError(path, f"/{IMAGES}/{cam} step {t}: not a decodable image")
        return np.ascontiguousarray(img[:, :, ::-1])  # OpenCV decodes BGR


@DATASETS.register("agilex")
def open_split(root: str | os.PathLike[str], split: str) -> AgilexSplit:
    """Open and check ``<root>/<split>``; :class:`DatasetError` names the first bad file."""
    return AgilexSplit(split_dir(root, split))


# -------------------------------------------------------------------- writing
def write_episode(path: str | os.PathLike[str], *, qpos: np.ndarray, action: np.ndarray,
                  images: Mapping[str, np.ndarray], qvel: np.ndarray | None = None,
                  effort: np.ndarray | None = None, instruction: str | None = None,
                  task: str | None = None) -> Path:
    """Write one episode file in the layout above (uncompressed images), atomically: a temp
    file beside ``path``, renamed into place once closed. Refuses an existing ``path``."""
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path}: exists; an episode is never overwritten")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    steps = len(qpos)
    try:
        with _h5py().File(tmp, "w") as f:
            f.attrs["sim"] = True
            f.attrs["compress"] = False
            if instruction is not None:
                f.attrs["instruction"] = instruction
            if task is not None:
                f.attrs["task"] = task
            f.create_dataset(QPOS, data=np.asarray(qpos, np.float32))
            f.create_dataset(QVEL, data=np.asarray(
                np.zeros((steps, JOINTS)) if qvel is None else qvel, np.float32))
            f.create_dataset(EFFORT, data=np.asarray(
                np.zeros((steps, JOINTS)) if effort is None else effort, np.float32))
            f.create_dataset(ACTION, data=np.asarray(action, np.float32))
            for cam in CAMERAS:
                img = np.asarray(images[cam], np.uint8)
                f.create_dataset(f"{IMAGES}/{cam}", data=img, chunks=(1, *img.shape[1:]))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


__all__ = ["AgilexSplit", "CAMERAS", "FRAME_CAMERAS", "JOINTS", "LAYOUT", "check_episode",
           "open_split", "write_episode"]
