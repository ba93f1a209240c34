"""``mowm embed-text``: the text cache of every unique instruction a later stage can meet.

That is the annotations of both clip splits plus the evaluation phrase of every task (what the
CALVIN-protocol rollouts instruct), so no stage after this one loads a text model.
"""

from __future__ import annotations

import argparse

from mowm.config import Params


def instructions(params: Params) -> list[str]:
    """Unique instructions: clip annotations (training, validation), then evaluation phrases
    (CALVIN's, and with ``data.format: agilex`` the dual-arm table's task texts, which
    ``eval-agilex`` gives)."""
    from mowm.data.clips import load_index
    from mowm.paths import SPLITS, clips_split
    from mowm.sim.language import EVAL_ANNOTATIONS

    out: list[str] = []
    for split in SPLITS:
        _, meta = load_index(clips_split(params, split))
        out += meta["lang"]["ann"]
    out += list(EVAL_ANNOTATIONS.values())
    if params.data.format == "agilex":
        from mowm.agilex.tasks import TASKS

        out += [TASKS.get(t)().instruction for t in TASKS.names()]
    return list(dict.fromkeys(out))


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``embed-text`` subcommand."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("embed-text", help="cache text features of all instructions")
    add_params_arg(p)
    p.add_argument("--out", default=None, help="output npz (default: <text.root>/<profile>/...)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry: embed and write the cache; 0 on success."""
    import time

    from mowm.encoders.text import encode_text, save_text_embeddings
    from mowm.paths import text_file

    t0 = time.perf_counter()
    sentences = instructions(params)
    emb = encode_text(sentences, params.text)
    out = args.out or text_file(params)
    save_text_embeddings(out, emb)
    longest = int(emb.mask.sum(1).max())
    print(f"embed-text: {len(sentences)} instructions -> tokens {tuple(emb.tokens.shape)} "
          f"({params.text.encoder}; longest {longest} of {emb.max_tokens} tokens) in "
          f"{time.perf_counter() - t0:.1f} s -> {out}")
    return 0


__all__ = ["instructions", "register", "run"]
