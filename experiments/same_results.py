"""Whether two runs made the same evaluations and reports: every chain of each results.jsonl
under two folders (its outcome; the seconds and video paths left out), and report files with
the commit and MLflow run ids masked.

    python experiments/same_results.py --chains <new>/seen_none <old>/results/eval/mowm_none_seen
    python experiments/same_results.py --reports <new>/reports <old>/reports
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

VOLATILE = re.compile(r"[0-9a-f]{40}|`[0-9a-f]{8}`|runs/[0-9a-f]{32}|experiments/\d+")


def chains(root: Path) -> dict[tuple[str, int], dict]:
    out = {}
    for f in sorted(root.rglob("results.jsonl")):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            if r.get("kind") == "chain":
                r.pop("seconds", None)
                r.pop("video", None)
                out[str(f.relative_to(root)), r["index"]] = r
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--chains", nargs=2, type=Path)
    p.add_argument("--reports", nargs=2, type=Path)
    args = p.parse_args()
    if args.chains:
        a, b = (chains(d) for d in args.chains)
        print(f"chains: {len(a)} and {len(b)}, the same: {a == b}")
    if args.reports:
        for f in ("table1.md", "table2.md", "tasks.md", "summary.json"):
            x, y = (VOLATILE.sub("X", (d / f).read_text()) for d in args.reports)
            print(f"{f}: the same but for the commit and run ids: {x == y}")


if __name__ == "__main__":
    main()
