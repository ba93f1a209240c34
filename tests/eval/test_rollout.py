"""Tests of the CALVIN-protocol evaluator: chains, summary, resume, metadata, videos."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from mowm.config import ROOT, Params, load_params
from mowm.eval.chains import get_chains, sequences_path
from mowm.eval.results import ResultsLog, ResultsMismatch, read_jsonl, summarize, summary_lines
from mowm.eval.rollout import evaluate
from mowm.provenance import machine
from mowm.sim.sequences import sample_sequences

HEADER = {"policy": "expert", "scene": "D", "sequences": "s.json", "ep_len": 10,
          "chain_length": 2, "code": "0123456789abcdef"}


def _params(**eval_kw: object) -> Params:
    p = load_params(ROOT / "params.yaml")
    kw = {"chain_length": 1, "ep_len": 40, "videos": 0, "video_size": 64, "batch": 1,
          **eval_kw}  # batch 1: one chain at a time (params.yaml's default is 8)
    return dataclasses.replace(p, eval=dataclasses.replace(p.eval, **kw))


def _chain_lines(path: Path) -> list[dict]:
    return [r for r in read_jsonl(path)[0] if r["kind"] == "chain"]


# -- chains ------------------------------------------------------------------------------------
def test_sequences_are_saved_and_reused(tmp_path: Path) -> None:
    path, chains = get_chains("D", 4, 3, 2, root=tmp_path)
    assert path == tmp_path / "D_n4_seed3_len2.json" == sequences_path("D", 4, 3, 2, tmp_path)
    assert sequences_path("D", 4, 3, 5, tmp_path).name == "D_n4_seed3.json"
    assert [(s, tuple(t)) for s, t in sample_sequences(4, 3, 2)] == chains
    stamp = path.stat().st_mtime_ns
    again = get_chains("D", 4, 3, 2, root=tmp_path)[1]
    assert again == chains and path.stat().st_mtime_ns == stamp  # loaded, not rewritten
    data = json.loads(path.read_text())
    data["sequences"] = data["sequences"][:3]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="expected 4 chains"):
        get_chains("D", 4, 3, 2, root=tmp_path)


# -- summary -----------------------------------------------------------------------------------
def test_summary_math_on_records() -> None:
    recs = [
        {"tasks": ["a", "b", "c"], "successes": [True, True, True]},
        {"tasks": ["a", "c", "b"], "successes": [True, False]},
        {"tasks": ["b", "a", "c"], "successes": [False]},
        {"tasks": ["c", "b", "a"], "successes": [True, True, False]},
    ]
    s = summarize(recs, chain_length=3)
    assert s["num_sequences"] == 4
    assert s["sr1"] == pytest.approx(0.75)
    assert s["sr2"] == pytest.approx(0.5)
    assert s["sr3"] == pytest.approx(0.25)
    assert s["avg_len"] == pytest.approx((3 + 1 + 0 + 2) / 4)
    assert s["per_task"]["a"] == {"attempts": 3, "successes": 2, "failures": 1,
                                  "rate": pytest.approx(2 / 3)}
    assert s["per_task"]["b"]["attempts"] == 3 and s["per_task"]["b"]["successes"] == 2
    assert s["per_task"]["c"] == {"attempts": 3, "successes": 2, "failures": 1,
                                  "rate": pytest.approx(2 / 3)}
    assert summary_lines(s, 3) == ["sr1: 0.750 sr2: 0.500 sr3: 0.250", "avg_len: 1.50"]
    empty = summarize([], chain_length=5)
    assert empty["sr5"] == 0.0 and empty["avg_len"] == 0.0 and empty["per_task"] == {}


# -- the JSONL log -----------------------------------------------------------------------------
def _chain(i: int) -> dict:
    return {"index": i, "tasks": ["a"], "successes": [True], "completed": 1}


def test_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    with ResultsLog(path, HEADER) as log:
        log.append(_chain(0))
        log.append(_chain(1))
    with open(path, "a") as fh:
        fh.write('{"kind": "chain", "index": 2, "tas')  # killed mid-write
    with ResultsLog(path, HEADER) as log:
        assert sorted(log.chains) == [0, 1]
        assert not path.read_text().endswith("tas")  # rewritten without it
        log.append(_chain(2))
        with pytest.raises(ValueError, match="already"):
            log.append(_chain(1))
    assert [r["index"] for r in _chain_lines(path)] == [0, 1, 2]
    lines = path.read_text().splitlines()
    assert json.loads(lines[0])["kind"] == "header" and len(lines) == 4


def test_corrupt_middle_line_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps({"kind": "header", **HEADER}) + "\nnot json\n"
                    + json.dumps({"kind": "chain", **_chain(0)}) + "\n")
    with pytest.raises(ValueError, match="line 2"):
        ResultsLog(path, HEADER)


def test_mismatched_metadata_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    with ResultsLog(path, HEADER) as log:
        log.append(_chain(0))
    before = path.read_text()
    for key, value in (("policy", "mowm"), ("ep_len", 360), ("sequences", "other.json"),
                       ("scene", "A"), ("code", "fedcba9876543210"),
                       ("model", "retrained0123456")):
        with pytest.raises(ResultsMismatch, match=key):
            ResultsLog(path, {**HEADER, key: value})
    assert path.read_text() == before
    with ResultsLog(path, HEADER) as log:  # the lock was released by the refused opens
        assert sorted(log.chains) == [0]


def test_concurrent_writers_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    with ResultsLog(path, HEADER):
        with pytest.raises(ValueError, match="another evaluation"):
            ResultsLog(path, HEADER)


def test_evaluate_refuses_other_settings(tmp_path: Path) -> None:
    out, seqs = tmp_path / "out", tmp_path / "seqs"
    evaluate(_params(ep_len=5), num_sequences=1, workers=1, out=out, sequences_dir=seqs,
             progress=False)
    with pytest.raises(ValueError, match="ep_len"):
        evaluate(_params(ep_len=6), num_sequences=1, workers=1, out=out, sequences_dir=seqs,
                 progress=False)


# -- whole evaluations ---------------------------------------------------------------------------
def test_video_of_the_first_chain(tmp_path: Path) -> None:
    out = tmp_path / "out"
    s = evaluate(_params(videos=1, ep_len=25), num_sequences=2, workers=1, out=out,
                 sequences_dir=tmp_path / "seqs", progress=False)
    assert s["num_sequences"] == 2 and s["policy"] == "expert" and s["scene"] == "D"
    saved = json.loads((out / "results.json").read_text())
    assert saved["avg_len"] == s["avg_len"]
    assert saved["machine"] == machine() and saved["machine"]["cpu"]  # what decides the bits
    assert sorted(p.name for p in (out / "videos").iterdir()) == ["chain_0000.mp4"]
    rec = next(r for r in _chain_lines(out / "results.jsonl") if r["index"] == 0)
    cap = cv2.VideoCapture(str(out / "videos" / "chain_0000.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames == 1 + sum(rec["steps"])  # the initial frame, then one per step


def _cli(tmp_path: Path, *extra: str) -> list[str]:
    overlay = tmp_path / "overlay.yaml"
    # batch 1: each chain is appended as it ends, so a kill finds some chains done
    overlay.write_text("eval:\n  chain_length: 2\n  ep_len: 150\n  videos: 0\n  batch: 1\n")
    return [sys.executable, "-m", "mowm.cli", "eval", "--params", str(ROOT / "params.yaml"),
            "--params", str(overlay), "--policy", "expert", "--scene", "D",
            "--num-sequences", "5", "--out", str(tmp_path / "out"), "--no-progress", *extra]


def test_resume_after_a_killed_evaluation(tmp_path: Path) -> None:
    jsonl = tmp_path / "out" / "results.jsonl"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(_cli(tmp_path, "--workers", "2"), cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if jsonl.is_file() and _chain_lines(jsonl):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the evaluation finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the parent and its workers
    finally:
        proc.wait(timeout=30)
    first = {r["index"]: r for r in _chain_lines(jsonl)}
    assert 1 <= len(first) < 5
    res = subprocess.run(_cli(tmp_path, "--workers", "1"), cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    tail = res.stdout.strip().splitlines()[-2:]
    assert tail[0].startswith("sr1: ") and tail[0].count(" sr") == 1  # chain_length 2
    assert tail[1].startswith("avg_len: ")
    final = _chain_lines(jsonl)
    assert sorted(r["index"] for r in final) == list(range(5))  # each exactly once
    for rec in final:
        if rec["index"] in first:
            assert rec == first[rec["index"]]  # finished chains were not redone
    summary = json.loads((tmp_path / "out" / "results.json").read_text())
    assert summary["resumed"] == len(first) and summary["num_sequences"] == 5
    assert (tmp_path / "results" / "sequences" / "D_n5_seed0_len2.json").is_file()


def test_results_do_not_depend_on_workers(tmp_path: Path) -> None:
    kw = {"num_sequences": 3, "sequences_dir": tmp_path / "seqs", "progress": False}
    evaluate(_params(ep_len=30), workers=2, out=tmp_path / "pool", **kw)
    evaluate(_params(ep_len=30), workers=1, out=tmp_path / "serial", **kw)

    def outcome(name: str) -> dict:
        recs = _chain_lines(tmp_path / name / "results.jsonl")
        return {r["index"]: (r["tasks"], r["successes"], r["steps"]) for r in recs}

    assert outcome("pool") == outcome("serial")
    assert len(outcome("pool")) == 3


@pytest.mark.parametrize(("threads", "workers", "want"), [(1, 1, 1), ("null", 1, 2), (2, 2, 1)])
def test_the_cli_evaluates_on_eval_threads(tmp_path: Path, threads: object, workers: int,
                                           want: int) -> None:
    """``mowm eval`` pins eval.threads (null: base.threads) whatever the engine exports, shares
    them among its workers, and results.json records a worker's count (it decides the bits)."""
    overlay = tmp_path / "o.yaml"
    overlay.write_text(f"base: {{threads: 2}}\neval: {{threads: {threads}, workers: {workers}, "
                       "chain_length: 1, ep_len: 20, videos: 0, batch: 1}\n")
    out = tmp_path / "out"
    subprocess.run([sys.executable, "-m", "mowm.cli", "eval", "--params",
                    str(ROOT / "params.yaml"), "--params", str(overlay), "--policy", "expert",
                    "--scene", "D", "--num-sequences", "2", "--out", str(out), "--no-progress"],
                   cwd=tmp_path, env={**os.environ, "OMP_NUM_THREADS": "3"}, check=True,
                   capture_output=True, timeout=300)
    summary = json.loads((out / "results.json").read_text())
    assert summary["worker_threads"] == want and summary["workers"] == workers


def test_lockstep_blocks_give_the_expert_the_same_chains(tmp_path: Path) -> None:
    """eval.batch 3: blocks of chains in lockstep, one env each; the expert's chains (it plans
    per env, nothing batched) are those of the one-at-a-time run, and the header names the
    batch."""
    kw = {"num_sequences": 4, "sequences_dir": tmp_path / "seqs", "progress": False}
    p = _params(ep_len=150, chain_length=2)
    one = evaluate(p, workers=1, out=tmp_path / "one", **kw)
    three = evaluate(dataclasses.replace(p, eval=dataclasses.replace(p.eval, batch=3)),
                     workers=1, out=tmp_path / "three", **kw)

    def outcome(name: str) -> dict:
        recs = _chain_lines(tmp_path / name / "results.jsonl")
        return {r["index"]: (r["tasks"], r["successes"], r["steps"]) for r in recs}

    assert outcome("one") == outcome("three") and len(outcome("one")) == 4
    assert one["avg_len"] == three["avg_len"] and three["batch"] == 3
    assert read_jsonl(tmp_path / "three" / "results.jsonl")[0][0]["batch"] == 3
    assert read_jsonl(tmp_path / "one" / "results.jsonl")[0][0]["batch"] is None
