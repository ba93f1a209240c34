"""Hand-made results files of the report tests."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TASKS = ["open_drawer", "push_red_block_left", "turn_on_led", "move_slider_left", "close_drawer"]


def write_results(run_dir: Path, completed: Sequence[int], *, seeds: list[dict] | None = None,
                  variant: str = "concat", scene: str = "D") -> None:
    """``results.json`` / ``results.jsonl`` of chains that finished ``completed[i]`` subtasks."""
    from mowm.eval.results import summarize

    run_dir.mkdir(parents=True, exist_ok=True)
    recs = [{"kind": "chain", "index": i, "tasks": TASKS[:min(c + 1, 5)],
             "successes": [True] * c + ([False] if c < 5 else []), "completed": c}
            for i, c in enumerate(completed)]
    header = {"kind": "header", "policy": f"mowm_{variant}", "scene": scene, "ep_len": 360,
              "chain_length": 5}
    (run_dir / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in [header, *recs]))
    summary = {**summarize(recs), "policy": f"mowm_{variant}", "scene": scene,
               "machine": {"cpu": "Test CPU 9000", "cpu_capability": "AVX512", "torch": "2.13"}}
    if seeds is not None:
        summary["seeds"] = seeds
    (run_dir / "results.json").write_text(json.dumps(summary))


def write_tasks(run_dir: Path, k: int) -> None:
    """``mowm eval-tasks``'s results.json: task i of TASKS solved when ``i < k``."""
    from mowm.eval.tasks import summarize_tasks

    run_dir.mkdir(parents=True, exist_ok=True)
    recs = [{"scene": "A", "task": t, "successes": [i < k]} for i, t in enumerate(TASKS)]
    (run_dir / "results.json").write_text(json.dumps(summarize_tasks(recs)))
