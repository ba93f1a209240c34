"""``mowm preprocess``: CALVIN-format data -> aligned training clips (see :mod:`mowm.data.clips`).

A thin CLI module, so that building the parser of ``mowm`` does not import torch.
"""

from __future__ import annotations

import argparse

from mowm.config import Params


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``preprocess`` subcommand."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("preprocess", help="aligned training clips from a CALVIN dataset")
    add_params_arg(p)
    p.add_argument("--root", default=None, help="source dataset root (default: data.root)")
    p.add_argument("--out", default=None,
                   help="clips root; writes <out>/<base.profile>/ (default: clips.root)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: build the clips of both splits and print their counts; 0 on success."""
    from mowm.data.clips import preprocess
    from mowm.paths import clips_dir

    summary = preprocess(params, source=args.root, out=args.out, progress=not args.no_progress)
    c = params.clips
    for split, n in summary["splits"].items():
        print(f"preprocess: {split}: {n['clips']} clips ({n['clips_in_window']} inside their "
              f"window) from {n['windows_with_clips']}/{n['windows']} windows, {n['frames']} "
              f"frames stored, {n['dropped_past_episode_end']} dropped and "
              f"{n.get('held_past_episode_end', 0)} held past the episode end")
    print(f"preprocess: wrote {clips_dir(params, args.out)} (T={c.T}, interval={c.interval}, "
          f"chunk={c.chunk_len}, stride={c.stride}, {c.image_size}px) from {summary['source']}")
    return 0


__all__ = ["register", "run"]
