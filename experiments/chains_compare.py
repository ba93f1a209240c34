"""Paired avg-len difference of two `mowm rollout-policy` folders (two models, the same chains).

Table 2's paired bootstrap (:func:`mowm.report.compare.paired_bootstrap`) between any two
rollout folders that share chains, e.g. one variant's model under two recipes, both evaluated
with the same ``rollout.seeds`` and ``rollout.num_sequences``: the pairs are the chains keyed by
(seed, scene, chain index), so the difference is measured chain by chain. Prints one Markdown
row per ``--pair`` (``label=A_DIR,B_DIR``: A - B), with each folder's avg len, and with
``--pooled`` one more row over the chains of all pairs together:

    python experiments/chains_compare.py \\
        --pair none=<new arm>/seen3,<old arm>/seen3 --pair concat=<new>/seen3_concat,<old>/...

With ``--agilex`` the folders are `mowm eval-agilex` ones and the outcome is an episode's
success: the episode ``(seed, task, episode)`` draws its scene from the same rng in every
evaluation (:mod:`mowm.agilex.rollout`), so the pairs are the episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mowm.report.compare import chain_outcomes, paired_bootstrap  # noqa: E402


def episode_outcomes(folder: Path) -> dict[tuple, int]:
    """``{(seed, task, episode): success}`` of a `mowm eval-agilex` folder's results.jsonl
    (its first line is the header)."""
    lines = (folder / "results.jsonl").read_text().splitlines()[1:]
    return {(r["seed"], r["task"], r["episode"]): int(r["success"])
            for r in map(json.loads, filter(str.strip, lines))}


def row(label: str, a: dict[tuple, int], b: dict[tuple, int]) -> str:
    d = paired_bootstrap(a, b, (f"{label} A", f"{label} B"))
    shared = sorted(set(a) & set(b))
    mean = lambda o: sum(o[k] for k in shared) / len(shared)  # noqa: E731
    return (f"| {label} | {mean(a):.3f} | {mean(b):.3f} | {d.mean:+.3f} | "
            f"[{d.low:+.3f}, {d.high:+.3f}] | {d.pairs} | {'yes' if d.significant else 'no'} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pair", action="append", required=True, metavar="LABEL=A_DIR,B_DIR")
    p.add_argument("--pooled", action="store_true", help="also a row over all pairs' chains")
    p.add_argument("--agilex", action="store_true",
                   help="eval-agilex folders: the episodes' success")
    args = p.parse_args()
    read, what, unit = ((episode_outcomes, "success", "episodes") if args.agilex
                        else (chain_outcomes, "avg len", "chains"))
    print(f"| pair | A {what} | B {what} | A - B | 95 % paired bootstrap | {unit} "
          "| outside noise? |")
    print("|---|---|---|---|---|---|---|")
    pool_a: dict[tuple, int] = {}
    pool_b: dict[tuple, int] = {}
    for spec in args.pair:
        label, _, dirs = spec.partition("=")
        a_dir, _, b_dir = dirs.partition(",")
        if not label or not a_dir or not b_dir:
            p.error(f"--pair {spec!r}: expected LABEL=A_DIR,B_DIR")
        a, b = read(Path(a_dir)), read(Path(b_dir))
        print(row(label, a, b))
        pool_a.update({(label, *k): v for k, v in a.items()})
        pool_b.update({(label, *k): v for k, v in b.items()})
    if args.pooled:
        print(row("pooled", pool_a, pool_b))


if __name__ == "__main__":
    main()
