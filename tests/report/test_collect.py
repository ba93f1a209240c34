"""Measured rows: single evaluations (s.e. over chains) and per-seed breakdowns."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest
from report_helpers import write_results

from mowm.config import Params
from mowm.report.collect import (
    collect_rows,
    git_commit,
    mean_std,
    standard_error,
    summarize_variant,
    table1_variants,
    training_run_id,
)


def test_single_evaluation_standard_error(tmp_path: Path) -> None:
    write_results(tmp_path, [5, 3, 0, 2])
    row = summarize_variant("concat", tmp_path / "results.json", tmp_path / "results.jsonl")
    assert row.seeds == () and row.num_sequences == 4
    assert [s.mean for s in row.sr] == [0.75, 0.75, 0.5, 0.25, 0.25]
    assert all(s.spread is None for s in row.sr)
    assert row.avg_len.mean == 2.5
    assert row.avg_len.spread == pytest.approx(statistics.stdev([5, 3, 0, 2]) / 2)
    assert row.spread_kind == "s.e. over chains"


def test_seeds_mean_std(tmp_path: Path) -> None:
    seeds = [{"seed": s, "num_sequences": 10, "sr1": a, "sr2": 0.5, "sr3": 0.4, "sr4": 0.2,
              "sr5": 0.1, "avg_len": ln} for s, a, ln in [(0, 0.9, 2.0), (1, 0.7, 3.0)]]
    write_results(tmp_path, [1, 2], seeds=seeds)
    row = summarize_variant("concat", tmp_path / "results.json", tmp_path / "results.jsonl")
    assert row.seeds == (0, 1) and row.spread_kind == "std over seeds"
    assert row.num_sequences == 20
    assert row.sr[0].mean == pytest.approx(0.8)
    assert row.sr[0].spread == pytest.approx(math.sqrt(0.02))
    assert row.sr[1].spread == 0.0
    assert row.avg_len.mean == 2.5 and row.avg_len.spread == pytest.approx(math.sqrt(0.5))


def test_spread_helpers() -> None:
    assert standard_error([1.0]) is None
    assert standard_error([0, 2]) == pytest.approx(1.0)
    assert mean_std([3.0]).spread is None


def test_chain_count_mismatch(tmp_path: Path) -> None:
    write_results(tmp_path, [1, 2, 3])
    data = json.loads((tmp_path / "results.json").read_text())
    (tmp_path / "results.json").write_text(json.dumps({**data, "num_sequences": 5}))
    with pytest.raises(ValueError, match="3 chains"):
        summarize_variant("concat", tmp_path / "results.json", tmp_path / "results.jsonl")


def test_missing_file_named(project, params: Params) -> None:  # noqa: ANN001
    root = project(["concat"])
    with pytest.raises(FileNotFoundError, match="mowm_none_D/results.json"):
        collect_rows(params)
    assert not (root / "reports").exists()


def test_order_and_run_id(project, params: Params) -> None:  # noqa: ANN001
    root = project()
    assert table1_variants(params) == ["none", "pixel_only", "latent_only", "cross_attn",
                                       "concat", "adaptive", "state"]
    state = root / "models" / "policy" / "default" / "concat" / "trainer_state.json"
    state.parent.mkdir(parents=True)
    state.write_text(json.dumps({"run_id": "abc123"}))
    rows = {r.variant: r for r in collect_rows(params)}
    assert rows["concat"].run_id == "abc123" and training_run_id(params, "none") is None


def test_seeds_need_no_chain_file(project, params: Params) -> None:  # noqa: ANN001
    """mowm rollout-policy keeps its chains in seed_<s>/results.jsonl: the top one is absent."""
    root = project()
    d = root / "results" / "eval" / "mowm_none_D"
    data = json.loads((d / "results.json").read_text())
    seeds = [{"seed": s, **{k: data[k] for k in ("num_sequences", "sr1", "sr2", "sr3", "sr4",
                                                   "sr5", "avg_len")}} for s in (0, 1, 2)]
    (d / "results.json").write_text(json.dumps({**data, "seeds": seeds}))
    (d / "results.jsonl").unlink()
    rows = {r.variant: r for r in collect_rows(params)}
    assert rows["none"].seeds == (0, 1, 2) and rows["none"].num_sequences == 12
    assert rows["none"].avg_len.spread == 0.0
    (root / "results" / "eval" / "mowm_concat_D" / "results.jsonl").unlink()
    with pytest.raises(FileNotFoundError, match="mowm_concat_D/results.jsonl"):
        collect_rows(params)


def test_git_commit_is_dirty_except_below_ignored_folders(tmp_path: Path) -> None:
    """The commit a report names: ``+dirty`` when a tracked file changed, but not for the
    report's own folder, which the workflow deletes before rendering it anew."""
    import subprocess

    def git(*args: str) -> None:
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t.invalid", *args],
                       cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "table1.md").write_text("old")
    (tmp_path / "params.yaml").write_text("a: 1")
    git("init", "-q")
    git("add", "-A")
    git("commit", "-q", "-m", "x")
    head = git_commit(tmp_path)
    assert len(head) == 40 and "+" not in head
    (tmp_path / "reports" / "table1.md").unlink()
    assert git_commit(tmp_path) == head + "+dirty"
    assert git_commit(tmp_path, ignore=("reports",)) == head
    (tmp_path / "params.yaml").write_text("a: 2")
    assert git_commit(tmp_path, ignore=("reports",)) == head + "+dirty"
