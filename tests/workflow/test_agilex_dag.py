"""The AgileX branch's DAG (workflow/params/agilex.yaml): the embedded table is generated, every
variant is evaluated closed loop and Table 3 rendered; with real episodes nothing makes data."""

from __future__ import annotations

import re
from pathlib import Path

from workflow_helpers import ROOT, run_snakemake

AGILEX = "workflow/params/agilex.yaml"


def _jobs(*args: str) -> dict[str, int]:
    proc = run_snakemake(["-n", "--forceall", "--cores", "1", "all", *args], cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    table = proc.stdout.split("Job stats:")[1]
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M)}


def test_embedded_branch_dag() -> None:
    jobs = _jobs("--configfile", AGILEX)
    assert jobs["generate_agilex_data"] == 1 and jobs["render_table3"] == 1
    assert jobs["train_policy"] == jobs["eval_agilex"] == 6  # every variant but `state`
    assert not {"generate_sim_data", "rollout_policy", "eval_expert", "render_report"} & set(jobs)


def test_real_episodes_are_never_generated(tmp_path: Path) -> None:
    episodes = tmp_path / "my_episodes"
    (episodes / "training").mkdir(parents=True)
    overlay = tmp_path / "mine.yaml"
    overlay.write_text(f"data: {{root: {episodes}}}\n")
    jobs = _jobs("--configfile", AGILEX, str(overlay))
    assert "generate_agilex_data" not in jobs and jobs["preprocess_clips"] == 1
    assert "eval_agilex" not in jobs and jobs["render_table3"] == 1  # offline error only
