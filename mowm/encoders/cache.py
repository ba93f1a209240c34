"""The token cache: frozen V-JEPA 2 tokens s_i [N_s, D] of every clip frame (paper 3.1).

``mowm cache-tokens`` encodes the frame store of each clip split once with the frozen encoder
(:func:`mowm.encoders.vjepa.encode_frames`, pooled to ``tokens.grid``, in ``tokens.precision``
else ``base.precision``) and writes
``<tokens.root>/<profile>/<split>/tokens.npy``: float16 [F, N_s, D], rows aligned with the
clips' ``frames.npy`` (so a clip's ``frame_rows`` index both), memory-mapped on read.
``meta.json`` records the encoder's hash; :class:`TokenCache` refuses a cache whose hash is
not the encoder's, so a retrained encoder never meets stale tokens.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from mowm.config import Params
from mowm.data.safe_npy import DatasetError

FORMAT = "mowm-tokens/1"
TOKENS_FILE = "tokens.npy"
META_FILE = "meta.json"


class TokenCache:
    """The cached tokens of one split: :attr:`tokens` float16 memmap [F, N_s, D]."""

    def __init__(self, split_dir: str | os.PathLike[str], encoder_hash: str | None = None,
                 frames: int | None = None) -> None:
        self.path = Path(split_dir)
        meta_file = self.path / META_FILE
        if not meta_file.is_file():
            raise DatasetError(self.path, "no token cache here (run `mowm cache-tokens`)")
        try:
            self.meta: dict[str, Any] = json.loads(meta_file.read_text())
        except (OSError, ValueError) as e:
            raise DatasetError(meta_file, f"unreadable ({e})") from None
        if self.meta.get("format") != FORMAT:
            raise DatasetError(meta_file, f"format {self.meta.get('format')!r} is not {FORMAT}")
        if encoder_hash is not None and self.meta.get("encoder_hash") != encoder_hash:
            raise DatasetError(self.path, "stale token cache: written by encoder "
                               f"{str(self.meta.get('encoder_hash'))[:12]}, the encoder now is "
                               f"{encoder_hash[:12]} (rerun `mowm cache-tokens`)")
        try:
            self.tokens: np.ndarray = np.load(self.path / TOKENS_FILE, mmap_mode="r")
        except (OSError, ValueError) as e:
            raise DatasetError(self.path / TOKENS_FILE, f"unreadable ({e})") from None
        if self.tokens.dtype != np.float16 or self.tokens.ndim != 3:
            raise DatasetError(self.path / TOKENS_FILE, f"expected float16 [F, N_s, D], got "
                               f"{self.tokens.dtype} {self.tokens.shape}")
        if frames is not None and len(self.tokens) != frames:
            raise DatasetError(self.path, f"{len(self.tokens)} token rows for {frames} clip "
                               "frames: the clips changed since (rerun `mowm cache-tokens`)")

    @property
    def grid(self) -> int:
        return int(self.meta["grid"])

    @property
    def dim(self) -> int:
        return int(self.tokens.shape[-1])

    @property
    def encoder_hash(self) -> str:
        return str(self.meta["encoder_hash"])

    def __len__(self) -> int:
        return len(self.tokens)


def write_split(out: Path, frames: np.ndarray, encode: Any, *, grid: int, encoder_hash: str,
                batch_size: int, info: dict[str, Any], progress: bool = False) -> int:
    """Encode uint8 ``frames`` [F, H, W, 3] in batches with ``encode`` (float [B,3,H,W] in
    [0, 1] -> [B, N_s, D]) into ``out/tokens.npy`` and ``out/meta.json``; returns N_s."""
    import torch
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    arr = None
    with torch.no_grad():
        for i in tqdm(range(0, len(frames), batch_size), desc=f"tokens {out.name}",
                      disable=not progress, unit="batch"):
            x = torch.from_numpy(np.array(frames[i:i + batch_size]))  # a writable copy
            tok = encode(x.permute(0, 3, 1, 2).float().div_(255.0)).to(torch.float16).numpy()
            if arr is None:
                arr = np.lib.format.open_memmap(out / TOKENS_FILE, mode="w+", dtype=np.float16,
                                                shape=(len(frames), *tok.shape[1:]))
            arr[i:i + len(tok)] = tok
    if arr is None:
        raise DatasetError(out, "no frames to encode")
    arr.flush()
    n_s, dim = int(arr.shape[1]), int(arr.shape[2])
    del arr
    meta = {"format": FORMAT, "encoder_hash": encoder_hash, "grid": grid, "n_tokens": n_s,
            "dim": dim, "frames": len(frames), "dtype": "float16", **info}
    (out / META_FILE).write_text(json.dumps(meta, indent=1))
    return n_s


def cache_tokens(params: Params, *, progress: bool = True) -> dict[str, Any]:
    """Encode both clip splits with the frozen encoder into the token root (atomically)."""
    from mowm.data.clips import ClipDataset
    from mowm.encoders.vjepa import encode_frames, encoder_hash, load_encoder, native_grid
    from mowm.io import atomic_dir
    from mowm.paths import SPLITS, clips_split, encoder_dir, tokens_root
    from mowm.train.precision import precision, stage_precision

    enc_dir = encoder_dir(params)
    model = load_encoder(enc_dir)
    digest = encoder_hash(enc_dir)
    grid = params.tokens.grid or native_grid(model)
    kind = stage_precision(params.base, params.tokens)

    def encode(x: Any) -> Any:
        with precision(kind):
            return encode_frames(model, x, params.tokens.grid).float()

    summary: dict[str, Any] = {"encoder": str(enc_dir), "encoder_hash": digest,
                               "precision": kind, "splits": {}}
    with atomic_dir(tokens_root(params), overwrite=True) as tmp:
        for split in SPLITS:
            ds = ClipDataset(clips_split(params, split))
            t0 = time.perf_counter()
            n_s = write_split(tmp / split, ds.frames, encode, grid=grid,
                              encoder_hash=digest, batch_size=params.tokens.batch_size,
                              info={"encoder_dir": str(enc_dir), "clips": str(ds.path),
                                    "precision": kind},
                              progress=progress)
            dt = time.perf_counter() - t0
            summary["splits"][split] = {"frames": len(ds.frames), "n_tokens": n_s,
                                        "seconds": round(dt, 2)}
        (tmp / META_FILE).write_text(json.dumps({"format": FORMAT, **summary}, indent=1))
    return summary


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``cache-tokens`` subcommand."""
    from mowm.cli import add_stage_parser

    add_stage_parser(subparsers, "cache-tokens", "frozen V-JEPA 2 tokens of every clip frame", run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success."""
    from mowm.paths import tokens_root

    s = cache_tokens(params, progress=not args.no_progress)
    for split, n in s["splits"].items():
        print(f"cache-tokens: {split}: {n['frames']} frames x {n['n_tokens']} tokens in "
              f"{n['seconds']} s ({n['frames'] / max(n['seconds'], 1e-9):.0f} frames/s)")
    print(f"cache-tokens: wrote {tokens_root(params)} (encoder {s['encoder']}, "
          f"{s['encoder_hash'][:12]})")
    return 0


__all__ = ["FORMAT", "TokenCache", "cache_tokens", "register", "run", "write_split"]
