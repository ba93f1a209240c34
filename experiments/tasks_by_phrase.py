"""Per-task single-task success of one policy under several phrase measures, side by side.

Each ``--runs LABEL=DIR`` is a ``mowm eval-tasks --out DIR`` of the same policy (e.g. the
evaluation phrase, ``eval_tasks: {phrase: train}``, ``policy: {instruction_snap: true}``);
rows go to ``--out`` (one per start), the table to stdout:

    python experiments/tasks_by_phrase.py --arm <name> --runs eval=<arm>/tasks \\
        train=<arm>/tasks_train snap=<arm>/tasks_snap \\
        --out experiments/results/tasks_by_phrase15.jsonl
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arm", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", default="r15")
    p.add_argument("--runs", nargs="+", required=True, help="LABEL=DIR of eval-tasks outputs")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    table: dict[str, dict[str, list[int]]] = {}
    rows = []
    for spec in args.runs:
        label, d = spec.split("=", 1)
        per = collections.defaultdict(list)
        for line in (Path(d) / "results.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r.get("kind") != "chain":
                continue
            per[r["task"]].append(int(r["completed"]))
            rows.append({"arm": args.arm, "seed": args.seed, "data": args.data, "phrase": label,
                         "scene": r["scene"], "task": r["task"], "completed": r["completed"]})
        table[label] = per
        print(f"{label}: {sum(map(sum, per.values()))} / {sum(map(len, per.values()))}")
    for task in sorted(next(iter(table.values()))):
        print(f"{task:28s}", "  ".join(f"{lab} {sum(t.get(task, []))}/{len(t.get(task, []))}"
                                       for lab, t in table.items()))
    if args.out:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))


if __name__ == "__main__":
    main()
