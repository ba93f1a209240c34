"""Sharded evaluations (:mod:`mowm.eval.shards`): shards of ``mowm eval`` and of
``rollout-policy``, merged by the run without ``--shard``, give the one-process results."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mowm.config import ROOT, Params, load_params
from mowm.eval.results import ResultsMismatch, read_jsonl
from mowm.eval.rollout import evaluate
from mowm.eval.seeded import evaluate_seeds
from mowm.eval.shards import parse_shard, shard_dir, take_shard

TIMING = ("elapsed_s", "chain_seconds", "resumed", "wall_s", "workers", "worker_threads")


def _params(**eval_kw: object) -> Params:
    p = load_params(ROOT / "params.yaml")
    kw = {"chain_length": 2, "ep_len": 40, "videos": 0, "batch": 2, **eval_kw}
    return dataclasses.replace(p, eval=dataclasses.replace(p.eval, **kw))


def _chains(path: Path) -> dict[int, tuple]:
    return {r["index"]: (r["tasks"], r["successes"], r["steps"])
            for r in read_jsonl(path)[0] if r["kind"] == "chain"}


def _same(a: dict, b: dict) -> None:
    assert {k: v for k, v in a.items() if k not in TIMING} == \
        {k: v for k, v in b.items() if k not in TIMING}


def test_parse_shard() -> None:
    assert parse_shard("1/4") == (1, 4) and parse_shard(" 0 / 1 ") == (0, 1)
    for bad in ("4/4", "1", "-1/2", "a/b"):
        with pytest.raises(ValueError, match="--shard"):
            parse_shard(bad)
    assert take_shard([0, 1, 2, 3, 4], (1, 2)) == [1, 3] and take_shard([0, 1], None) == [0, 1]


def test_merged_shards_equal_one_process(tmp_path: Path) -> None:
    """Five chains in blocks of 2 ([0, 1], [2, 3], [4]): shard 0/2 runs blocks 0 and 2, shard
    1/2 block 1; the merge runs nothing and writes the one-process results.json."""
    kw = {"num_sequences": 5, "sequences_dir": tmp_path / "seqs", "progress": False,
          "workers": 1}
    one = evaluate(_params(), out=tmp_path / "one", **kw)
    out = tmp_path / "sharded"
    s0 = evaluate(_params(), out=out, shard=(0, 2), **kw)
    s1 = evaluate(_params(), out=out, shard=(1, 2), **kw)
    assert sorted(_chains(shard_dir(out, (0, 2)) / "results.jsonl")) == [0, 1, 4]
    assert sorted(_chains(shard_dir(out, (1, 2)) / "results.jsonl")) == [2, 3]
    assert (s0["num_sequences"], s1["num_sequences"], s0["shard"]) == (3, 2, "0/2")
    assert not (out / "results.json").exists()
    merged = evaluate(_params(), out=out, **kw)
    assert merged["resumed"] == 5  # every chain came from a shard
    assert _chains(out / "results.jsonl") == _chains(tmp_path / "one" / "results.jsonl")
    _same(merged, one)


def test_a_shard_of_another_run_is_refused(tmp_path: Path) -> None:
    kw = {"num_sequences": 2, "sequences_dir": tmp_path / "seqs", "progress": False,
          "workers": 1}
    out = tmp_path / "out"
    evaluate(_params(ep_len=30), out=out, shard=(0, 2), **kw)
    with pytest.raises(ResultsMismatch, match="0-of-2.*another run.*ep_len"):
        evaluate(_params(ep_len=40), out=out, **kw)
    assert not (out / "results.json").exists()


def test_rollout_shards_balance_over_seeds_and_merge(tmp_path: Path) -> None:
    """rollout-policy's shards take every other block of all the seeds' and scenes' blocks;
    the run without a shard pools the one-process summary."""
    p = _params(batch=1)
    p = dataclasses.replace(p, rollout=dataclasses.replace(
        p.rollout, seeds=[0, 1], num_sequences=3, ep_len=40, videos=0))
    kw = {"split": "seen", "sequences_dir": tmp_path / "seqs", "progress": False}
    one = evaluate_seeds(p, "expert", tmp_path / "one", **kw)
    out = tmp_path / "sharded"
    assert evaluate_seeds(p, "expert", out, shard=(0, 2), **kw) is None
    assert evaluate_seeds(p, "expert", out, shard=(1, 2), **kw) is None
    counts = [sum(len(_chains(f)) for f in out.glob(f"seed_*/*/shards/{k}-of-2/results.jsonl"))
              for k in (0, 1)]
    assert counts == [3, 3]  # six one-chain blocks over the two seeds and three scenes
    merged = evaluate_seeds(p, "expert", out, **kw)
    assert merged is not None and one is not None
    _same(merged, one)
