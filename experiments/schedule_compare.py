"""How Snakemake packed a run's policy phase: from its log, when each job started and ended;
from its ``benchmarks/``, each rule's seconds. The policy phase runs from the first
``train_policy`` start to the end of ``all``; ``eval_expert`` counts in it wherever it ran.

    python experiments/schedule_compare.py experiments/results/s25/schedule_run/before_6867694 \
        experiments/results/s25/schedule_run/after_51179d2

Each folder holds ``snakemake.log`` (``.snakemake/log/<time>.snakemake.log`` of the run) and
``benchmarks/<rule>/*.tsv``.
"""

from __future__ import annotations

import argparse
import csv
import re
from datetime import datetime
from pathlib import Path

RULES = ("eval_expert", "train_policy", "rollout_policy", "rollout_policy_seen", "eval_tasks")


def jobs(log: Path) -> list[dict]:
    """Each job of the log: rule, wildcards, start and end times."""
    out: list[dict] = []
    by_id: dict[str, dict] = {}
    ts = None
    for line in log.read_text().splitlines():
        if m := re.match(r"\[(\w{3} \w{3}\s+\d+ [\d:]+ \d{4})\]", line):
            ts = datetime.strptime(re.sub(r"\s+", " ", m.group(1)), "%a %b %d %H:%M:%S %Y")
        elif m := re.match(r"\s*(?:local)?rule (\w+):", line):
            out.append({"rule": m.group(1), "start": ts, "end": None, "wildcards": ""})
        elif out and (m := re.match(r"\s+jobid: (\d+)", line)) and out[-1]["end"] is None:
            by_id[m.group(1)] = out[-1]
        elif out and (m := re.match(r"\s+wildcards: (.*)", line)):
            out[-1]["wildcards"] = m.group(1)
        elif m := re.match(r"Finished jobid: (\d+)", line):
            if m.group(1) in by_id:
                by_id[m.group(1)]["end"] = ts
    return out


def seconds(bench: Path, rule: str) -> float:
    """The summed wall seconds of ``rule``'s benchmark files."""
    total = 0.0
    for f in sorted((bench / rule).glob("*.tsv")):
        rows = list(csv.DictReader(f.open(), delimiter="\t"))
        total += float(rows[-1]["s"])
    return total


def phase(run: Path) -> dict[str, float]:
    js = jobs(run / "snakemake.log")
    trains = [j for j in js if j["rule"] == "train_policy"]
    start = min(j["start"] for j in trains)
    end = max(j["end"] for j in js if j["end"] is not None)
    trained = max(j["end"] for j in trains)
    row = {"phase_min": (end - start).total_seconds() / 60,
           "trainings_span_min": (trained - start).total_seconds() / 60,
           "after_last_training_min": (end - trained).total_seconds() / 60}
    expert = [j for j in js if j["rule"] == "eval_expert" and j["end"] is not None]
    if expert and expert[0]["end"] <= start:  # it ran before the phase: count it in
        row["phase_min"] += (expert[0]["end"] - expert[0]["start"]).total_seconds() / 60
    for rule in RULES:
        row[f"{rule}_s"] = seconds(run / "benchmarks", rule)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    args = p.parse_args()
    rows = {r.name: phase(r) for r in args.runs}
    keys = list(next(iter(rows.values())))
    print("| | " + " | ".join(rows) + " |\n|---|" + "---|" * len(rows))
    for k in keys:
        print(f"| {k} | " + " | ".join(f"{r[k]:.1f}" for r in rows.values()) + " |")


if __name__ == "__main__":
    main()
