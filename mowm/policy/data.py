"""Clips as stage 2 reads them: cached world-model features plus the clip's own data.

Item ``i`` of :class:`PolicyClips` is the batch mapping :class:`mowm.policy.Policy` takes:
``phi_pixel`` / ``phi_latent`` (from :class:`~mowm.policy.features.FeatureCache`, only the
streams asked for), ``frame`` [3, H, W] (the current frame; for variants that read it),
``text_pooled`` [D_text] (the instruction's pooled embedding), ``robot_obs`` [15],
``scene_obs`` [24] (for variants that read it) and ``actions`` [chunk, 7] (raw
``rel_actions``).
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


class PolicyClips(Dataset):
    """The clips of one split with their features (``needs``: the policy's batch keys)."""

    def __init__(self, clips_dir: str | os.PathLike[str], features_dir: str | os.PathLike[str],
                 text: TextEmbeddings, needs: tuple[str, ...], *,
                 hashes: dict[str, str] | None = None, limit: int | None = None) -> None:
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
        self.n = len(self.clips) if limit is None else min(limit, len(self.clips))
        idx = self.clips.index
        lang = idx["lang_index"][self.clips.clips[:self.n]]
        self.text_rows = text.rows([self.clips.anns[int(i)] for i in lang])
        self.pooled = text.pooled

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, Any]:
        c = self.clips[i]
        item: dict[str, Any] = {
            "text_pooled": torch.from_numpy(self.pooled[self.text_rows[i]].copy()),
            "robot_obs": c["robot_obs"].float(),
            "actions": c["actions"].float(),
        }
        if "frame" in self.needs:
            item["frame"] = c["frames"][0]
        if "scene_obs" in self.needs:
            row = int(c["frame_rows"][0])
            item["scene_obs"] = torch.from_numpy(self.clips.index["scene_obs"][row].copy())
        assert self.features is not None or not self.streams
        for s in self.streams:
            item[s] = torch.from_numpy(np.asarray(self.features.arrays[s][i], dtype=np.float32))
        return item

    def batch(self, n: int | None = None) -> dict[str, torch.Tensor]:
        """The first ``n`` items (default all) stacked."""
        items = [self[i] for i in range(min(self.n, n or self.n))]
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}

    @property
    def path(self) -> Path:
        return self.clips.path


__all__ = ["PolicyClips"]
