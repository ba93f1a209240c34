"""Clips as stage 2 reads them: cached world-model features plus the clip's own data.

Item ``i`` of :class:`PolicyClips` is the batch mapping :class:`mowm.policy.Policy` takes:
``phi_pixel`` / ``phi_latent`` (from :class:`~mowm.policy.features.FeatureCache`, only the
streams asked for), ``frame`` [3, H, W] (the current frame; for variants that read it),
``text_pooled`` [D_text] (the instruction's pooled embedding), ``robot_obs`` [15],
``scene_obs`` [24] (for variants that read it), each camera of ``policy.cameras`` [3, H, W]
(``rgb_gripper``, ``rgb_left_wrist``, ...), ``target_obs`` [6] (the commanded TCP pose,
with ``policy.commanded_pose``), ``fixtures`` [6, 3] (the scene's fixture positions, with
``policy.fusion.state.scene_layout``) and ``actions`` [chunk, 7] (raw ``rel_actions``).

With ``paraphrases`` (``policy.paraphrases``, training only) each draw of a clip takes the
pooled embedding of a random one of the split's instructions for the clip's task (drawn from
torch's global RNG, which the trainer's checkpoints restore), so the instruction says which
task, never which demonstration: an augmentation for the held-out evaluation phrases.
With ``tasks`` (``policy.text: task``, a :class:`~mowm.policy.instructions.TaskConditions` of
the training split) every clip's ``text_pooled`` is its task's condition, whatever its phrase
(a held-out clip of a task without training clips: its instruction's nearest training phrase's).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from mowm.data.clips import ClipDataset
from mowm.encoders.text import TextEmbeddings
from mowm.policy.features import FeatureCache
from mowm.policy.instructions import TaskConditions


class PolicyClips(Dataset):
    """The clips of one split with their features (``needs``: the policy's batch keys)."""

    def __init__(self, clips_dir: str | os.PathLike[str], features_dir: str | os.PathLike[str],
                 text: TextEmbeddings, needs: tuple[str, ...], *,
                 hashes: dict[str, str] | None = None, limit: int | None = None,
                 paraphrases: bool = False, tasks: TaskConditions | None = None) -> None:
        if paraphrases and tasks is not None:
            raise ValueError("policy: paraphrases and text: task exclude each other")
        self.clips = ClipDataset(clips_dir)
        self.needs = tuple(needs)
        streams = [s for s in ("phi_pixel", "phi_latent") if s in self.needs]
        self.features = FeatureCache(features_dir, hashes, clips=len(self.clips)) if streams \
            else None
        if self.features is not None:
            missing = [s for s in streams if s not in self.features.arrays]
            if missing:
                raise ValueError(f"{features_dir}: no {missing} in the feature cache")
        self.streams = streams
        if "target_obs" in self.needs and "target_obs" not in self.clips.index:
            raise ValueError(f"{clips_dir}: the clips index has no target_obs (made before "
                             "policy.commanded_pose existed): rerun `mowm preprocess`")
        self.cameras = tuple(k for k in self.needs if k.startswith("rgb_"))  # policy.cameras
        for key in self.cameras:
            self.clips.camera(key)  # clips made without it: one error naming clips.cameras
        self.fixtures = None  # [rows, 6, 3] with policy.fusion.state.scene_layout
        if "fixtures" in self.needs:
            from mowm.policy.scene_objects import frame_fixtures

            self.fixtures = frame_fixtures(self.clips)
        self.n = len(self.clips) if limit is None else min(limit, len(self.clips))
        idx = self.clips.index
        lang = idx["lang_index"][self.clips.clips[:self.n]]
        if tasks is None:
            self.text_rows = text.rows([self.clips.anns[int(i)] for i in lang])
            self.pooled = text.pooled
        else:
            self.text_rows = tasks.rows([self.clips.tasks[int(i)] for i in lang],
                                        [self.clips.anns[int(i)] for i in lang])
            self.pooled = tasks.table
        self.choices: np.ndarray | None = None  # [n, K] text rows of the clip's task, padded
        self.n_choices: np.ndarray | None = None
        if paraphrases:
            by_task: dict[str, list[int]] = {}
            for r, task in zip(text.rows(self.clips.anns), self.clips.tasks, strict=True):
                rows = by_task.setdefault(task, [])
                if int(r) not in rows:
                    rows.append(int(r))
            k = max(len(v) for v in by_task.values())
            table = {t: v + [v[0]] * (k - len(v)) for t, v in by_task.items()}
            tasks = [self.clips.tasks[int(i)] for i in lang]
            self.choices = np.asarray([table[t] for t in tasks], dtype=np.int64)
            self.n_choices = np.asarray([len(by_task[t]) for t in tasks], dtype=np.int64)

    def _text(self, ix: np.ndarray) -> torch.Tensor:
        """Pooled text of clips ``ix`` (a random paraphrase of the task with ``paraphrases``)."""
        rows = self.text_rows[ix]
        if self.choices is not None:
            assert self.n_choices is not None
            u = torch.rand(len(ix), dtype=torch.float64).numpy()
            pick = np.minimum((u * self.n_choices[ix]).astype(np.int64), self.n_choices[ix] - 1)
            rows = self.choices[ix, pick]
        return torch.from_numpy(self.pooled[rows].copy())

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, Any]:
        c = self.clips[i]
        item: dict[str, Any] = {
            "text_pooled": self._text(np.asarray([i]))[0],
            "robot_obs": c["robot_obs"].float(),
            "actions": c["actions"].float(),
        }
        if "frame" in self.needs:
            item["frame"] = c["frames"][0]
        for key in self.cameras:
            row = int(c["frame_rows"][0])
            item[key] = torch.from_numpy(np.array(self.clips.camera(key)[row])) \
                .permute(2, 0, 1).float().div_(255.0)
        for key in ("scene_obs", "target_obs"):
            if key in self.needs:
                row = int(c["frame_rows"][0])
                item[key] = torch.from_numpy(self.clips.index[key][row].copy())
        if self.fixtures is not None:
            item["fixtures"] = torch.from_numpy(self.fixtures[int(c["frame_rows"][0])].copy())
        assert self.features is not None or not self.streams
        for s in self.streams:
            item[s] = torch.from_numpy(np.asarray(self.features.arrays[s][i], dtype=np.float32))
        return item

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        """Items ``indices`` stacked, read with one fancy index per array (what a DataLoader
        with :func:`collate_batch` fetches: the same tensors as stacking ``self[i]``)."""
        ix = np.asarray(indices, dtype=np.int64)
        if len(ix) and (ix.min() < 0 or ix.max() >= self.n):
            raise IndexError(f"clip indices outside 0..{self.n - 1}")
        c = self.clips.clips[ix]
        idx = self.clips.index
        rows = idx["clip_frame_rows"][c]  # [B, T+1]
        out: dict[str, torch.Tensor] = {
            "text_pooled": self._text(ix),
            "robot_obs": torch.from_numpy(idx["robot_obs"][rows[:, 0]].astype(np.float32)),
            "actions": torch.from_numpy(idx["actions"][c].astype(np.float32)),
        }
        if "frame" in self.needs:
            out["frame"] = read_images(self.clips.frames, rows[:, 0])
        for key in self.cameras:  # the other cameras (policy.cameras), the same rows
            out[key] = read_images(self.clips.camera(key), rows[:, 0])
        for key in ("scene_obs", "target_obs"):
            if key in self.needs:
                out[key] = torch.from_numpy(idx[key][rows[:, 0]].astype(np.float32))
        if self.fixtures is not None:
            out["fixtures"] = torch.from_numpy(self.fixtures[rows[:, 0]])
        assert self.features is not None or not self.streams
        for s in self.streams:
            out[s] = torch.from_numpy(np.asarray(self.features.arrays[s][ix], dtype=np.float32))
        return out

    def batch(self, n: int | None = None) -> dict[str, torch.Tensor]:
        """The first ``n`` items (default all) stacked."""
        return self.__getitems__(list(range(min(self.n, n or self.n))))

    @property
    def path(self) -> Path:
        return self.clips.path


def read_images(store: np.ndarray, rows: np.ndarray) -> torch.Tensor:
    """Rows ``rows`` of a uint8 frame store [F, H, W, 3] -> float [B, 3, H, W] in [0, 1] (read
    in sorted order: a memmap reads sorted rows faster)."""
    order = np.argsort(rows, kind="stable")
    frames = np.empty((len(rows), *store.shape[1:]), dtype=np.uint8)
    frames[order] = store[rows[order]]
    return torch.from_numpy(frames).permute(0, 3, 1, 2).float().div_(255.0)


def collate_batch(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The DataLoader's collate_fn for :class:`PolicyClips`: its ``__getitems__`` already
    stacked the batch."""
    return batch


__all__ = ["PolicyClips", "collate_batch", "read_images"]
