"""Training clips with aligned temporal sampling (paper section 3.1, last paragraph).

Both world models and the policy read the same clips, so the pixel WM, the latent WM and the
actions line up step for step. Inside every language-annotated window ``[s, e]`` of a
CALVIN-format split a clip starts at each ``k = s, s + stride, ... <= e`` and holds

* frames ``k, k + interval, ..., k + T * interval`` (the current frame and ``T`` futures);
* the action chunk of the same physical time at the control rate: ``rel_actions`` of frames
  ``k .. k + chunk - 1`` (``chunk`` = ``T * interval`` unless params shorten it);
* ``robot_obs`` of frame ``k`` and the annotation index into the split's ``lang``.

A clip needs frames up to ``k + T * interval`` of its own episode; clips that run past the
episode end are dropped (counted in the metadata), or with ``clips.episode_end: hold`` kept
with the episode's last frame and last (absolute) action repeated past its end (counted too).
A clip may run past its window's end, since the window start is what CALVIN labels;
``in_window`` in the index says whether it stays inside. With ``clips.idle: drop`` the offsets
count an episode's non-idle frames only (:mod:`mowm.data.idle`: steps that leave the
commanded target unchanged with the fingers at rest), so no chunk asks the policy to wait.

On disk, per split, ``<clips.root>/<profile>/<split>/``:

* ``frames.npy``: uint8 ``[F, H, W, 3]`` of exactly the frames the clips use (memory-mappable);
* ``frames_<key>.npy``: the same rows of each of ``clips.cameras``' other cameras (none by
  default);
* ``index.npz``: per frame row ``frame_ids``, ``robot_obs``, ``scene_obs``, ``target_obs``
  (the controller's commanded target before the frame's action: for CALVIN the TCP pose, xyz +
  euler, the previous frame's absolute ``actions``, the measured TCP at an episode's first
  frame; for AgileX the previous ``/action``, qpos at the first frame), ``frame_scene``
  (the row's entry of meta ``scenes``, the split's ``scene_info`` names; -1 outside them); per clip
  ``clip_frame_ids`` / ``clip_frame_rows`` ``[N, T+1]``, ``action_slice`` ``[N, 2]`` (source
  frame ids, stop exclusive), ``actions`` ``[N, chunk, A]`` (A = 7 for CALVIN, 14 for AgileX),
  ``lang_index``, ``episode``,
  ``in_window``;
* ``meta.json``: source path, params, counts, the annotations' text and task names, and the
  format's :class:`~mowm.data.formats.FrameLayout` (``layout``: the vector widths; CALVIN's
  15 / 24 / 7, AgileX's 14 / 0 / 14).

The profile directory is written inside :func:`~mowm.data.calvin.atomic_dir` (temp then
rename), and every byte depends only on the source data and params (fixed zip timestamps).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm import tqdm

from mowm.config import ClipsConfig, Params
from mowm.config_sections import ParamsError
from mowm.data.calvin import SPLITS, CalvinSplit, DatasetError, atomic_dir
from mowm.data.formats import CALVIN_LAYOUT, FrameLayout, open_dataset_split
from mowm.data.idle import active_frames
from mowm.paths import clips_dir

FORMAT = "mowm-clips/1"
INDEX_FILE = "index.npz"
FRAMES_FILE = "frames.npy"


def camera_file(key: str) -> str:
    """The frame store of camera ``key`` of ``clips.cameras`` (``frames_<key>.npy``)."""
    return f"frames_{key}.npy"


META_FILE = "meta.json"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class ClipPlan:
    """Where the clips of one split come from (source frame ids; no pixels yet)."""

    frame_ids: np.ndarray  # [N, T+1] current + future frames
    action_start: np.ndarray  # [N] first frame of the action chunk (= current frame k)
    action_ids: np.ndarray  # [N, chunk] source frame of every action (held at the episode end)
    lang_index: np.ndarray  # [N]
    episode: np.ndarray  # [N] row of ep_start_end_ids
    in_window: np.ndarray  # [N] bool: the last future frame is inside the window
    windows: int
    dropped: int  # clip starts whose span runs past the episode end
    held: int = 0  # clips kept past the episode end, its last frame and action repeated
    idle: int = 0  # idle frames left out of the timelines (clips.idle: drop)


def plan_clips(split: CalvinSplit, cfg: ClipsConfig) -> ClipPlan:
    """Aligned sampling: frame ids ``k + i * interval`` (i = 0..T), actions from ``k``.

    The offsets count the frames of the episode's timeline: all its frames, or with
    ``clips.idle: drop`` its non-idle ones (:func:`mowm.data.idle.active_frames`)."""
    hold = cfg.episode_end == "hold"
    if hold and not split.layout.absolute_actions:
        raise ParamsError(f"clips.episode_end: hold repeats the last action past an episode's "
                          f"end, which holds the robot still only for absolute targets; "
                          f"{split.path}'s '{split.layout.action_key}' are relative: use drop")
    eps = split.ep_start_end_ids
    order = np.argsort(eps[:, 0], kind="stable")
    starts = eps[order, 0]
    windows = np.asarray(split.lang["info"]["indx"], dtype=np.int64).reshape(-1, 2)
    offsets = np.arange(cfg.T + 1, dtype=np.int64) * cfg.interval
    chunk = np.arange(cfg.chunk_len, dtype=np.int64)
    timelines: dict[int, np.ndarray] = {}
    frames, actions, rows = [], [], []
    dropped = held = 0
    for j, (s, e) in enumerate(windows):
        pos = int(np.searchsorted(starts, s, side="right")) - 1
        if pos < 0 or e > eps[order[pos], 1]:
            raise DatasetError(split.path, f"annotation {j} window ({s}, {e}) is not within "
                                           "one episode")
        ep = int(order[pos])
        if ep not in timelines:
            lo, hi = int(eps[ep, 0]), int(eps[ep, 1])
            timelines[ep] = np.arange(lo, hi + 1, dtype=np.int64) if cfg.idle == "keep" \
                else active_frames(split, lo, hi, cfg.idle_eps)
        line = timelines[ep]
        last = len(line) - 1
        first_p = int(np.searchsorted(line, s))
        end_p = int(np.searchsorted(line, e, side="right")) - 1
        for p in range(first_p, end_p + 1, cfg.stride):
            if p + cfg.span > last:
                if not hold:
                    dropped += 1
                    continue
                held += 1
            frames.append(line[np.minimum(p + offsets, last)])
            actions.append(line[np.minimum(p + chunk, last)])
            rows.append((j, ep, p + cfg.span <= last and line[min(p + cfg.span, last)] <= e))
    arr = np.array(rows, dtype=np.int64).reshape(-1, 3)
    frame_ids = np.array(frames, dtype=np.int64).reshape(-1, cfg.T + 1)
    return ClipPlan(frame_ids=frame_ids, action_start=frame_ids[:, 0].copy(),
                    action_ids=np.array(actions, dtype=np.int64).reshape(-1, cfg.chunk_len),
                    lang_index=arr[:, 0].copy(), episode=arr[:, 1].copy(),
                    in_window=arr[:, 2].astype(bool), windows=len(windows), dropped=dropped,
                    held=held, idle=sum(int(eps[ep, 1] - eps[ep, 0] + 1) - len(line)
                                        for ep, line in timelines.items()))


def resize_image(img: np.ndarray, size: int) -> np.ndarray:
    """``img`` [H, W, 3] uint8 as ``size`` x ``size`` (area filter down, bilinear up)."""
    if img.shape[:2] == (size, size):
        return img
    import cv2

    shrink = img.shape[0] >= size and img.shape[1] >= size
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA if shrink
                      else cv2.INTER_LINEAR)


def save_npz(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez`` with fixed member timestamps, so equal arrays give equal bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arrays[name]),
                                          allow_pickle=False)


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def build_split(split: CalvinSplit, cfg: ClipsConfig, out: Path, *, source: str,
                progress: bool = True) -> dict[str, Any]:
    """Write the clips of one split into directory ``out``; returns its metadata."""
    plan = plan_clips(split, cfg)
    n, chunk = len(plan.frame_ids), cfg.chunk_len
    if n == 0:
        raise DatasetError(split.path, f"no clip fits: every annotated window's clips need "
                                       f"{cfg.span} frames (T*interval) before the episode end")
    frame_ids = np.unique(plan.frame_ids)
    action_ids = np.unique(plan.action_ids)
    rows = np.searchsorted(frame_ids, plan.frame_ids)
    if cfg.cameras:  # a camera the format's frames lack: one error before anything is written
        try:
            split.frame(int(frame_ids[0]), list(cfg.cameras))
        except DatasetError as e:
            raise DatasetError(e.path, f"clips.cameras {list(cfg.cameras)}: {e.message}") from None
    out.mkdir(parents=True, exist_ok=True)
    size = cfg.image_size
    lay = split.layout  # what the format's frames hold (mowm.data.formats.FrameLayout)
    store = np.lib.format.open_memmap(out / FRAMES_FILE, mode="w+", dtype=np.uint8,
                                      shape=(len(frame_ids), size, size, 3))
    cams = {key: np.lib.format.open_memmap(out / camera_file(key), mode="w+", dtype=np.uint8,
                                           shape=(len(frame_ids), size, size, 3))
            for key in cfg.cameras}  # the other cameras' images, the same rows
    robot_obs = np.zeros((len(frame_ids), lay.robot_obs), np.float32)
    scene_obs = np.zeros((len(frame_ids), lay.scene_obs), np.float32)
    rel = np.zeros((len(action_ids), lay.action_dim), np.float32)
    # the controller's commanded target before frame k's action: frame k-1's absolute target,
    # the measured state at an episode's first frame (a reset sets the target there)
    ep_starts = np.sort(split.ep_start_end_ids[:, 0])
    first = ep_starts[np.searchsorted(ep_starts, frame_ids, side="right") - 1] == frame_ids
    prev_ids = frame_ids[~first] - 1
    prev_actions: dict[int, np.ndarray] = {}
    wanted = np.union1d(np.union1d(frame_ids, action_ids), prev_ids)
    source_shape: list[int] | None = None
    is_frame, is_action = np.isin(wanted, frame_ids), np.isin(wanted, action_ids)
    is_prev = np.isin(wanted, prev_ids)
    r = a = 0
    for i, fid in enumerate(tqdm(wanted, desc=f"preprocess {split.path.name}", unit="frame",
                                 disable=not progress, leave=False)):
        keys = [lay.action_key] if is_action[i] else []
        if is_prev[i] and lay.target_key not in keys:
            keys.append(lay.target_key)
        keys += ["rgb_static", "robot_obs", "scene_obs", *cams] if is_frame[i] else []
        f = split.frame(int(fid), keys)
        if is_prev[i]:
            prev_actions[int(fid)] = np.asarray(f[lay.target_key], np.float32)[:lay.target_dim]
        if is_frame[i]:
            img = f["rgb_static"]
            if source_shape is None:
                source_shape, source_file = list(img.shape), split.frame_path(int(fid))
            elif list(img.shape) != source_shape:  # either one may be the odd one: name both
                raise DatasetError(split.frame_path(int(fid)), f"rgb_static {img.shape} differs "
                                   f"from {tuple(source_shape)} of {source_file.name}, the "
                                   "first frame read; the frames of a split share one size")
            store[r] = resize_image(img, size)
            for key, cam in cams.items():
                cam[r] = resize_image(f[key], size)
            robot_obs[r], scene_obs[r] = f["robot_obs"], f["scene_obs"]
            r += 1
        if is_action[i]:
            rel[a] = f[lay.action_key]
            a += 1
    for arr in (store, *cams.values()):
        arr.flush()
    del store, cams
    scene_names = sorted(split.scene_info, key=lambda k: split.scene_info[k][0])
    frame_scene = np.full(len(frame_ids), -1, np.int64)  # the scene_info range of each row
    for i, name in enumerate(scene_names):
        lo, hi = split.scene_info[name]
        frame_scene[(frame_ids >= lo) & (frame_ids <= hi)] = i
    target_obs = robot_obs[:, :lay.target_dim].copy()
    for row in np.flatnonzero(~first):
        target_obs[row] = prev_actions[int(frame_ids[row]) - 1]
    act_rows = np.searchsorted(action_ids, plan.action_ids)
    save_npz(out / INDEX_FILE, {
        "frame_ids": frame_ids, "robot_obs": robot_obs, "scene_obs": scene_obs,
        "target_obs": target_obs, "frame_scene": frame_scene,
        "clip_frame_ids": plan.frame_ids, "clip_frame_rows": rows.astype(np.int64),
        "action_slice": np.stack([plan.action_start, plan.action_start + chunk], axis=1)
        if cfg.idle == "keep" else np.stack([plan.action_ids[:, 0], plan.action_ids[:, -1] + 1], 1),
        "actions": rel[act_rows], "lang_index": plan.lang_index, "episode": plan.episode,
        "in_window": plan.in_window,
    })
    lang = split.lang["language"]
    meta = {
        "format": FORMAT, "split": split.path.name,
        "source": {"root": source, "split": split.path.name},
        "params": {**asdict(cfg), "chunk_len": chunk, "span": cfg.span},
        "image_shape": [size, size, 3], "source_image_shape": source_shape,
        "counts": {"windows": plan.windows, "windows_with_clips": len(np.unique(plan.lang_index)),
                   "clips": n, "clips_in_window": int(plan.in_window.sum()),
                   "dropped_past_episode_end": plan.dropped,
                   "held_past_episode_end": plan.held, "idle_frames_dropped": plan.idle,
                   "frames": len(frame_ids),
                   "action_frames": len(action_ids)},
        "lang": {"ann": [str(x) for x in lang["ann"]], "task": [str(x) for x in lang["task"]]},
        "scenes": scene_names,
        "layout": asdict(lay),
    }
    _write_json(out / META_FILE, meta)
    return meta


def preprocess(params: Params, *, source: str | None = None, out: str | None = None,
               progress: bool = True) -> dict[str, Any]:
    """Build the clips of every split of ``source`` (default ``data.root``) atomically."""
    src = source if source is not None else params.data.root
    final = clips_dir(params, out)
    splits = [open_dataset_split(params.data.format, src, s) for s in SPLITS]
    summary: dict[str, Any] = {"format": FORMAT, "source": str(src), "splits": {}}
    with atomic_dir(final, overwrite=True) as tmp:
        for sp in splits:
            meta = build_split(sp, params.clips, tmp / sp.path.name, source=str(src),
                               progress=progress)
            summary["splits"][sp.path.name] = meta["counts"]
        summary["params"] = meta["params"]
        _write_json(tmp / META_FILE, summary)
    return summary


# --------------------------------------------------------------------------- reading
def load_index(split_dir: str | os.PathLike[str]) -> tuple[dict[str, np.ndarray], dict]:
    """``(index arrays, meta)`` of a clips split directory, checked for format."""
    d = Path(split_dir)
    try:
        meta = json.loads((d / META_FILE).read_text())
        with np.load(d / INDEX_FILE, allow_pickle=False) as z:
            index = {k: z[k] for k in z.files}
    except FileNotFoundError as e:
        raise DatasetError(d, f"not a clips directory ({Path(e.filename).name} is missing); "
                              "run `mowm preprocess`") from None
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise DatasetError(d, f"unreadable clips index ({e})") from None
    if meta.get("format") != FORMAT:
        raise DatasetError(d / META_FILE, f"format {meta.get('format')!r} is not {FORMAT}")
    return index, meta


def clips_layout(split_dir: str | os.PathLike[str]) -> FrameLayout:
    """The :class:`~mowm.data.formats.FrameLayout` a clips split was built with (CALVIN's for
    clips written before the layout was recorded)."""
    _, meta = load_index(split_dir)
    return FrameLayout(**meta["layout"]) if "layout" in meta else CALVIN_LAYOUT


class LazyFrames:
    """Mixin of the datasets that read a clips split's frame store: :attr:`frames` memory-maps
    ``<path>/frames.npy`` on first use, and pickling drops the map, so that each DataLoader
    worker opens its own."""

    path: Path
    _frames: np.ndarray | None = None
    _cameras: dict[str, np.ndarray] | None = None

    @property
    def frames(self) -> np.ndarray:
        """The memory-mapped uint8 frame store [F, H, W, 3]."""
        if self._frames is None:
            self._frames = np.load(self.path / FRAMES_FILE, mmap_mode="r")
        return self._frames

    def camera(self, key: str) -> np.ndarray:
        """The memory-mapped store [F, H, W, 3] of another camera (``clips.cameras``), the
        same rows as :attr:`frames`."""
        if self._cameras is None:
            self._cameras = {}
        if key not in self._cameras:
            f = self.path / camera_file(key)
            if not f.is_file():
                raise DatasetError(self.path, f"no {camera_file(key)}: these clips were made "
                                   f"without camera {key!r} (add it to clips.cameras and rerun "
                                   "`mowm preprocess`)")
            self._cameras[key] = np.load(f, mmap_mode="r")
        return self._cameras[key]

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_frames": None, "_cameras": None}


class ClipDataset(LazyFrames, Dataset):
    """The clips of one split; item ``i`` is a dict of

    ``frames`` float [T+1, 3, H, W] in [0, 1] (current frame first), ``actions`` float
    [chunk, A] (the action labels from the current frame on: CALVIN's 7-d ``rel_actions``,
    AgileX's 14 joint targets), ``robot_obs`` float [15 or 14] (current
    frame), ``lang_index`` (into the source split's ``lang`` and :attr:`anns`), ``task`` (str)
    and ``frame_rows`` long [T+1] (rows of the frame store, what per-frame caches index).
    ``in_window_only`` keeps only the clips that end inside their annotated window.
    """

    def __init__(self, split_dir: str | os.PathLike[str], *, in_window_only: bool = False):
        self.path = Path(split_dir)
        self.index, self.meta = load_index(self.path)
        keep = self.index["in_window"] if in_window_only else np.ones(
            len(self.index["lang_index"]), dtype=bool)
        self.clips = np.flatnonzero(keep)
        p = self.meta["params"]
        self.T, self.interval, self.chunk = int(p["T"]), int(p["interval"]), int(p["chunk_len"])
        self.image_size = int(p["image_size"])
        self.tasks: list[str] = self.meta["lang"]["task"]
        self.anns: list[str] = self.meta["lang"]["ann"]

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, i: int) -> dict[str, Any]:
        c = int(self.clips[i])
        rows = self.index["clip_frame_rows"][c]
        frames = torch.from_numpy(np.ascontiguousarray(self.frames[rows]))
        lang = int(self.index["lang_index"][c])
        return {
            "frames": frames.permute(0, 3, 1, 2).float().div_(255.0),
            "actions": torch.from_numpy(self.index["actions"][c].copy()),
            "robot_obs": torch.from_numpy(self.index["robot_obs"][rows[0]].copy()),
            "lang_index": lang,
            "task": self.tasks[lang],
            "frame_rows": torch.from_numpy(rows.copy()),
        }


__all__ = ["ClipDataset", "ClipPlan", "LazyFrames", "build_split", "camera_file",
           "clips_layout", "load_index", "plan_clips", "preprocess", "resize_image", "save_npz"]
