"""Stage 2's view of the frozen world models: Phi_pixel (eq. 3) and Phi_latent (eq. 2) of a
current frame and an instruction, and the feature cache that every policy variant shares.

:class:`WorldModels` loads what a policy needs (the pixel world model G; the V-JEPA 2 encoder E
and the latent world model F) frozen, and computes for frames [B, 3, H, W] in [0, 1]

* ``phi_pixel`` [B, T, N_s, C_low]: one UNet pass of G (:meth:`PixelWorldModel.features`)
  whose noise is one sample's draw from a generator seeded with ``base.seed``, shared by every
  item of a batch (``shared_noise``), so a clip's features do not depend on its batch: the
  cache (batches) and a rollout (one frame) compute the same numbers;
* ``phi_latent`` [B, T, N_s, C_latent]: F's autoregressive rollout ``predict(E(x_0), c)``.

Both run in ``features.precision`` (else ``base.precision``; :mod:`mowm.train.precision`) and
come out fp32. The precision is part of :attr:`WorldModels.hashes`, so a policy trained on a
cache of one precision refuses a planner that computes the features in another.

``mowm cache-features`` stores both for every clip of both splits as fp16 memmaps in
``<features.root>/<profile>/<split>/`` (rows = clip index), with the hashes of the models
that made them; :class:`FeatureCache` refuses features of other models.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mowm.config import Params
from mowm.data.safe_npy import DatasetError

FORMAT = "mowm-features/1"
META_FILE = "meta.json"
STREAMS = ("phi_pixel", "phi_latent")


def model_hash(path: str | Path) -> str:
    """sha256 (16 hex) over the files of a saved model directory (name, size, bytes)."""
    p = Path(path)
    files = sorted(f for f in p.iterdir() if f.is_file() and not f.name.startswith("."))
    if not files:
        raise FileNotFoundError(f"{p}: no saved model here")
    h = hashlib.sha256()
    for f in files:
        h.update(f"{f.name}\0{f.stat().st_size}\0".encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


class WorldModels:
    """The frozen world models of stage 2 (only the streams in ``streams`` are loaded)."""

    def __init__(self, params: Params, streams: tuple[str, ...] = STREAMS,
                 device: str = "cpu") -> None:
        from mowm.encoders.text import load_text_embeddings
        from mowm.paths import encoder_dir, model_dir, text_file
        from mowm.train.precision import stage_precision

        self.params, self.streams, self.device = params, tuple(streams), device
        self.precision = stage_precision(params.base, params.features)
        self.text = load_text_embeddings(text_file(params))
        self.hashes: dict[str, str] = {"precision": self.precision}
        self.pixel = self.encoder = self.latent = None
        if "phi_pixel" in self.streams:
            from mowm.world_models.pixel import load_pixel_wm

            d = model_dir(params.pixel_wm, params)
            self.pixel = load_pixel_wm(d, device).requires_grad_(False)
            self.hashes["pixel_wm"] = model_hash(d)
        if "phi_latent" in self.streams:
            from mowm.encoders.vjepa import encoder_hash, load_encoder
            from mowm.world_models.latent import load_latent_wm

            self.encoder = load_encoder(encoder_dir(params)).to(device)
            d = model_dir(params.latent_wm, params)
            self.latent = load_latent_wm(d, device).requires_grad_(False)
            self.hashes["encoder"] = encoder_hash(encoder_dir(params))[:16]
            self.hashes["latent_wm"] = model_hash(d)

    def text_inputs(self, instructions: list[str]) -> tuple[torch.Tensor, torch.Tensor,
                                                            torch.Tensor]:
        """Text tokens [B, N_c, D], mask [B, N_c] and pooled [B, D] of ``instructions``."""
        rows = self.text.rows(instructions)
        t = torch.from_numpy(self.text.tokens[rows]).to(self.device)
        m = torch.from_numpy(self.text.mask[rows]).to(self.device)
        p = torch.from_numpy(self.text.pooled[rows]).to(self.device)
        return t, m, p

    @torch.no_grad()
    def features(self, frame: torch.Tensor, instructions: list[str]) -> dict[str, torch.Tensor]:
        """The streams of ``frame`` [B, 3, H, W] in [0, 1] under ``instructions`` (see module)."""
        from mowm.encoders.vjepa import encode_frames
        from mowm.train.precision import precision

        frame = frame.to(self.device)
        text, mask, _ = self.text_inputs(instructions)
        out: dict[str, torch.Tensor] = {}
        with precision(self.precision, self.device):
            if self.pixel is not None:
                gen = torch.Generator(self.device).manual_seed(self.params.base.seed)
                out["phi_pixel"] = self.pixel.features(frame, text, mask, gen, shared_noise=True)
            if self.latent is not None:
                tok = encode_frames(self.encoder, frame, self.params.tokens.grid)
                out["phi_latent"] = self.latent.predict(tok, text, mask)
        return {k: v.float() for k, v in out.items()}


class FeatureCache:
    """Cached features of one split: ``arrays[stream]`` float16 memmap [N_clips, T, N_s, C]."""

    def __init__(self, split_dir: str | Path, hashes: dict[str, str] | None = None,
                 clips: int | None = None) -> None:
        self.path = Path(split_dir)
        f = self.path / META_FILE
        if not f.is_file():
            raise DatasetError(self.path, "no feature cache here (run `mowm cache-features`)")
        self.meta: dict[str, Any] = json.loads(f.read_text())
        if self.meta.get("format") != FORMAT:
            raise DatasetError(f, f"format {self.meta.get('format')!r} is not {FORMAT}")
        for k, v in (hashes or {}).items():
            if self.meta["hashes"].get(k) != v:
                raise DatasetError(self.path, f"stale feature cache: made by {k} "
                                   f"{self.meta['hashes'].get(k)}, the model now is {v} "
                                   "(rerun `mowm cache-features`)")
        self.arrays = {s: np.load(self.path / f"{s}.npy", mmap_mode="r")
                       for s in self.meta["streams"]}
        if clips is not None and any(len(a) != clips for a in self.arrays.values()):
            raise DatasetError(self.path, f"feature rows differ from the {clips} clips "
                               "(rerun `mowm cache-features`)")


def cache_features(params: Params, *, progress: bool = True) -> dict[str, Any]:
    """Features of every clip of both splits (atomically replaces the profile's cache)."""
    from tqdm import tqdm

    from mowm.data.clips import ClipDataset
    from mowm.io import atomic_dir
    from mowm.paths import SPLITS, clips_split, features_root

    wm = WorldModels(params)
    root = features_root(params)
    summary: dict[str, Any] = {"hashes": wm.hashes, "splits": {}}
    bs = params.features.batch_size
    with atomic_dir(root, overwrite=True) as tmp:
        for split in SPLITS:
            ds = ClipDataset(clips_split(params, split))
            rows0 = ds.index["clip_frame_rows"][ds.clips, 0]
            anns = [ds.anns[int(i)] for i in ds.index["lang_index"][ds.clips]]
            out, arrays, t0 = tmp / split, {}, time.perf_counter()
            out.mkdir()
            for i in tqdm(range(0, len(ds), bs), desc=f"features {split}", disable=not progress):
                x = torch.from_numpy(np.array(ds.frames[rows0[i:i + bs]]))
                feats = wm.features(x.permute(0, 3, 1, 2).float().div_(255.0), anns[i:i + bs])
                for s, v in feats.items():
                    if s not in arrays:
                        arrays[s] = np.lib.format.open_memmap(
                            out / f"{s}.npy", mode="w+", dtype=np.float16,
                            shape=(len(ds), *v.shape[1:]))
                    arrays[s][i:i + len(v)] = v.to(torch.float16).cpu().numpy()
            shapes = {s: list(a.shape) for s, a in arrays.items()}
            for a in arrays.values():
                a.flush()
            meta = {"format": FORMAT, "streams": list(arrays), "shapes": shapes,
                    "hashes": wm.hashes, "seed": params.base.seed, "clips": str(ds.path)}
            (out / META_FILE).write_text(json.dumps(meta, indent=1))
            summary["splits"][split] = {"clips": len(ds), "shapes": shapes,
                                        "seconds": round(time.perf_counter() - t0, 1)}
    return summary


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``cache-features`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "cache-features", "frozen world-model features of all clips", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success."""
    s = cache_features(params, progress=not args.no_progress)
    for split, n in s["splits"].items():
        print(f"cache-features: {split}: {n['clips']} clips, {n['shapes']} in {n['seconds']} s")
    print(f"cache-features: models {s['hashes']}")
    return 0


__all__ = ["FORMAT", "STREAMS", "FeatureCache", "WorldModels", "cache_features",
           "model_hash", "register", "run"]
