"""Tests of the seeded rollouts: one evaluation per seed, pooled metrics and their spread."""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from pathlib import Path

from mowm.config import ROOT, Params, load_params
from mowm.eval.results import read_jsonl
from mowm.eval.seeded import evaluate_seeds, seed_dir, seed_params
from mowm.provenance import machine


def _params(**rollout_kw: object) -> Params:
    p = load_params(ROOT / "params.yaml")
    ev = dataclasses.replace(p.eval, chain_length=2, workers=1, video_size=64)
    ro = dataclasses.replace(p.rollout, **{"seeds": (0, 1), "num_sequences": 2, "ep_len": 200,
                                           "videos": 0, **rollout_kw})
    return dataclasses.replace(p, eval=ev, rollout=ro)


def _chains(path: Path) -> list[dict]:
    return [r for r in read_jsonl(path)[0] if r["kind"] == "chain"]


def test_seed_params_set_the_chains_and_limits() -> None:
    p = _params(videos=3)
    first, second = seed_params(p, 0, True), seed_params(p, 7, False)
    assert (first.eval.sequences_seed, first.eval.num_sequences, first.eval.ep_len) == (0, 2, 200)
    assert first.eval.videos == 3 and second.eval.videos == 0  # videos of the first seed only
    assert second.eval.sequences_seed == 7 and second.base == p.base


def test_seeds_pool_into_one_summary_and_resume(tmp_path: Path) -> None:
    p = _params()
    out = tmp_path / "out"
    s = evaluate_seeds(p, "expert", out, sequences_dir=tmp_path / "seq", progress=False)
    assert [row["seed"] for row in s["seeds"]] == [0, 1]
    assert s["num_sequences"] == 4 and all(r["num_sequences"] == 2 for r in s["seeds"])
    recs = {seed: _chains(seed_dir(out, seed) / "results.jsonl") for seed in (0, 1)}
    assert [r["tasks"] for r in recs[0]] != [r["tasks"] for r in recs[1]]  # other chains
    done = [r["completed"] for seed in (0, 1) for r in recs[seed]]
    assert s["avg_len"] == sum(done) / 4
    assert math.isclose(s["avg_len_sem"], statistics.stdev(done) / 2, abs_tol=1e-4)
    lens = [r["avg_len"] for r in s["seeds"]]
    assert math.isclose(s["avg_len_seed_std"], statistics.stdev(lens), abs_tol=1e-4)
    assert json.loads((out / "results.json").read_text()) == s
    assert s["machine"] == machine() and s["machine"]["cpu"]  # the report's provenance
    again = evaluate_seeds(p, "expert", out, sequences_dir=tmp_path / "seq", progress=False)
    per_seed = [json.loads((seed_dir(out, k) / "results.json").read_text()) for k in (0, 1)]
    assert all(r["resumed"] == 2 for r in per_seed)  # nothing rerun
    same = ("num_sequences", "sr1", "sr2", "avg_len", "per_task", "seeds", "avg_len_sem",
            "avg_len_seed_std")
    assert {k: again[k] for k in same} == {k: s[k] for k in same}


def test_seen_split_spreads_each_seeds_chains_over_the_training_scenes(tmp_path: Path) -> None:
    p = _params(seeds=(0,), num_sequences=3, seen_scenes=("A", "B"))
    out = tmp_path / "seen"
    s = evaluate_seeds(p, "expert", out, split="seen", sequences_dir=tmp_path / "seq",
                       progress=False)
    assert s["split"] == "seen" and s["scene"] == "A,B" and s["num_sequences"] == 3
    a = _chains(seed_dir(out, 0) / "A" / "results.jsonl")
    b = _chains(seed_dir(out, 0) / "B" / "results.jsonl")
    assert [r["index"] for r in a] == [0, 2] and [r["index"] for r in b] == [1]
    heads = [read_jsonl(seed_dir(out, 0) / sc / "results.jsonl")[0][0] for sc in ("A", "B")]
    assert [h["scene"] for h in heads] == ["A", "B"]
    assert s["seeds"][0]["num_sequences"] == 3
    assert s["avg_len"] == sum(r["completed"] for r in a + b) / 3
