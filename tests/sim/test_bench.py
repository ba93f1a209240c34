"""Tests of ``mowm bench``: the registry, the timing helper, safe actions, and a quick
``mowm bench sim`` end to end."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pytest

from mowm.bench import BENCHMARKS, load_benchmarks
from mowm.bench.core import Figure, measure_rate, render_table
from mowm.bench.sim import SAFE_BOX, SafeRandomActions
from mowm.cli import build_parser, main
from mowm.config import ROOT
from mowm.sim.env import EnvConfig, PlayTableEnv


def test_bench_subcommands_registered() -> None:
    assert "sim" in load_benchmarks()
    args = build_parser().parse_args(["bench", "sim", "--quick", "--json", "x.json"])
    assert args.bench_name == "sim" and args.quick and args.json == "x.json"
    assert callable(args.func)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "warp"])
    assert BENCHMARKS.get("sim").help


def test_measure_rate_times_calls() -> None:
    r = measure_rate(lambda: time.sleep(0.01), seconds=0.05, repeats=2, min_calls=2,
                     per_call=10)
    assert len(r.rates) == 2
    assert all(300 < x < 1010 for x in r.rates)  # 10 items per >= 10 ms call
    assert r.items >= 2 * 2 * 10 and r.seconds >= 0.1
    f = r.figure("s", "sleep", "items/s")
    assert f.lo <= f.value <= f.hi and f.repeats == 2


def test_render_table_rows() -> None:
    table = render_table([Figure("a", "one", 1234.4, "x/s", 1000.0, 1300.0, 3),
                          Figure("b", "two", 1.234, "x")], "title")
    lines = table.splitlines()
    assert lines[0] == "title" and lines[2].startswith("| section")
    assert lines[3].startswith("|--") and lines[3].rstrip("|").endswith(":")
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines[4:]]
    assert cells == [["a", "one", "1,234", "x/s", "1,000-1,300", "3"],
                     ["b", "two", "1.23", "x", "-", "1"]]


def test_safe_random_actions_stay_in_box() -> None:
    env = PlayTableEnv("A", EnvConfig(render=False))
    try:
        act = SafeRandomActions(env, seed=0)
        lo = np.array([b[0] for b in SAFE_BOX]) - 0.021
        hi = np.array([b[1] for b in SAFE_BOX]) + 0.021
        start, grips, path = env.robot.tcp_pose()[0], set(), []
        for _ in range(300):
            a = act()
            assert a.shape == (7,) and np.all(np.abs(a) <= 1)
            grips.add(a[6])
            env.step(a)
            assert np.all(env.robot.target_pos >= lo) and np.all(env.robot.target_pos <= hi)
            path.append(env.robot.tcp_pose()[0])
        assert grips == {1.0, -1.0}
        assert np.ptp(np.array(path), axis=0).max() > 0.1  # it really moves around
        assert np.linalg.norm(path[-1] - start) < 0.5
        # nothing but the robot's own links touched: no furniture, no blocks
        assert not [c for c in env.pb.getContactPoints(bodyA=env.robot.uid)
                    if c[2] != env.robot.uid]
    finally:
        env.close()


def test_bench_sim_quick_end_to_end(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    rc = main(["bench", "sim", "--params", str(ROOT / "params.yaml"), "--quick",
               "--json", str(out)])
    assert rc == 0
    printed = capfd.readouterr().out  # file descriptor 1: pybullet's C output included
    assert "mowm bench sim (quick" in printed and "argv[0]" not in printed
    data = json.loads(out.read_text())
    assert data["bench"] == "sim" and data["quick"] is True
    figs = data["figures"]
    sections = {f["section"] for f in figs}
    assert sections == {"physics", "control", "render", "control+render", "generate"}
    assert all(f["value"] > 0 and np.isfinite(f["value"]) for f in figs)
    render = [f for f in figs if f["section"] == "render" and f["name"].startswith("static")]
    assert {(f["detail"]["visual"], f["detail"]["size"]) for f in render} == {
        (v, s) for v in ("mesh", "collision", "box") for s in (64, 128, 200)}
    by = {f["name"]: f["value"] for f in figs}
    # a physics step is cheaper than a control step (8 physics steps + IK + info)
    assert by["stepSimulation, scene A"] > 4 * by[
        "30 Hz control step (8 physics steps), no rendering"]
    # the control step against the simulator's own ceiling of the same run (the 4x above: < 200 %)
    frac = by["control step / physics ceiling (stepSimulation/s / 8)"]
    assert 0 < frac < 200
    for v in ("mesh", "collision", "box"):  # more pixels cost more
        assert by[f"static camera 64px, robot {v}"] > by[f"static camera 200px, robot {v}"]
    gen = [f for f in figs if f["section"] == "generate"]
    assert len(gen) == 2 and all(f["detail"]["frames"] > 0 for f in gen)
    for f in figs:
        assert f["name"] in printed


def test_measure_rejects_bad_workers() -> None:
    from mowm.bench.sim import measure
    from mowm.config import load_params

    args = argparse.Namespace(quick=True, scene="A", workers=-1)
    with pytest.raises(ValueError, match="workers"):
        measure(args, load_params(ROOT / "params.yaml"))
