"""DVC as users meet it, on the real dvc.yaml: a local remote's push and pull of data, models and
checkpoints, ``dvc metrics show`` over every variant, and ``dvc exp run -S policy.lr=...``
rerunning exactly the stages that read ``policy``.

Each test works in a copy of a DVC repository made once from the session's smoke run (see
:mod:`dvc_helpers`): the smoke run's outputs, recorded by ``dvc commit`` (nothing retrains).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from dvc_helpers import (
    DVC_TIMEOUT_S,
    STATUS,
    digests,
    git,
    make_dvc_repo,
    must,
    remove,
    run_dvc,
    stage_names,
    stages_run,
)
from workflow_helpers import ROOT, SmokeRun

TRAINING = ("pretrain_encoder", "train_latent_wm", "train_latent_decoder", "train_pixel_wm")
PROFILE = "smoke"


@pytest.fixture(scope="module")
def dvc_repo(smoke_run: SmokeRun, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A git + DVC repository made from a copy of the smoke run (the fixture's own folder is
    read by other tests and stays as it is), its outputs committed, a local default remote."""
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    base = tmp_path_factory.mktemp("dvc")
    wf = base / "wf"
    shutil.copytree(smoke_run.wf, wf, symlinks=True)
    make_dvc_repo(wf, base / "remote")
    return wf


@pytest.fixture
def repo(dvc_repo: Path, tmp_path: Path) -> Path:
    """This test's own copy of :func:`dvc_repo` (its cache too; without DVC's state in .dvc/tmp,
    which is keyed by inode) with a remote of its own."""
    wf = tmp_path / "wf"
    shutil.copytree(dvc_repo, wf, symlinks=True,
                    ignore=lambda d, names: ["tmp"] if Path(d).name == ".dvc" else [])
    must(run_dvc(["remote", "modify", "local", "url", str(tmp_path / "remote")], wf))
    git(["commit", "-q", "-am", "a remote of its own"], wf)  # exp run starts from a clean tree
    return wf


def variants() -> list[str]:
    return yaml.safe_load((ROOT / "params.yaml").read_text())["policy"]["variants"]


def test_training_stages_track_their_checkpoints() -> None:
    """Each training stage has ``checkpoints/<stage>/<profile>`` (per variant for train_policy,
    as mowm.paths.ckpt_dir and mowm/policy/train.py write them) as a persist out."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name in TRAINING:
        assert {"checkpoints/" + name + "/${base.profile}": {"persist": True}} in \
            stages[name]["outs"], name
    assert {"checkpoints/train_policy/${base.profile}/${item}": {"persist": True}} in \
        stages["train_policy"]["do"]["outs"]


def test_commit_records_the_smoke_run(dvc_repo: Path) -> None:
    """After ``dvc commit`` (and sim_report's own run) every stage is up to date."""
    out = must(run_dvc(STATUS, dvc_repo))
    assert "up to date" in out, out
    lock = yaml.safe_load((dvc_repo / "dvc.lock").read_text())["stages"]
    assert sorted(lock) == sorted(stage_names(dvc_repo))
    for name in TRAINING:
        outs = {o["path"] for o in lock[name]["outs"]}
        assert f"checkpoints/{name}/{PROFILE}" in outs, name


def test_push_and_pull_through_a_local_remote(repo: Path) -> None:
    """``dvc push``; outputs and the cache deleted; ``dvc pull`` brings back the same bytes."""
    must(run_dvc(["push"], repo, timeout=DVC_TIMEOUT_S))
    assert any(p.is_file() for p in (repo.parent / "remote").rglob("*"))
    gone = ["data", "models", "checkpoints"]  # cached DVC outs (and DVC's .gitignore files)
    before = digests(repo, gone)
    assert any(k.startswith("checkpoints/train_policy/") for k in before)
    assert any(k.startswith("models/policy/") for k in before)
    remove(repo, [*gone, ".dvc/cache"])
    assert "up to date" not in must(run_dvc(STATUS, repo))
    must(run_dvc(["pull"], repo, timeout=DVC_TIMEOUT_S))
    git(["checkout", "--", "."], repo)  # DVC's .gitignore files there are git's, not DVC's
    assert digests(repo, gone) == before
    assert "up to date" in must(run_dvc(STATUS, repo))


def test_metrics_show_lists_every_variant(dvc_repo: Path) -> None:
    """``dvc metrics show --json`` reads each variant's rollout results (avg_len) and its
    training metrics."""
    shown = json.loads(must(run_dvc(["metrics", "show", "--json"], dvc_repo)))
    (workspace,) = shown.values()  # the only revision: the workspace ("" in DVC 3)
    files = workspace["data"]
    for v in variants():
        results = files.get(f"results/eval/mowm_{v}_D/results.json")
        assert results and "error" not in results, (v, sorted(files))
        assert "avg_len" in results["data"], (v, results)
        assert f"models/policy/{PROFILE}/{v}/metrics.json" in files, v


def test_exp_run_reruns_only_what_reads_policy(repo: Path) -> None:
    """``dvc exp run -S policy.lr=...`` reruns every variant's training and rollouts and the
    report, and nothing else (run for real, with shorter rollouts, which only the rollout stages
    and the report read, to keep it to minutes; ``exp run --dry`` works in a temporary copy
    without the outputs and fails), recorded as an experiment with the new lr, the workspace up
    to date afterwards."""
    lr = yaml.safe_load((repo / "params.yaml").read_text())["policy"]["lr"] * 3
    expected = {f"{stage}@{v}" for stage in ("train_policy", "rollout_policy",
                                             "rollout_policy_seen", "eval_tasks")
                for v in variants()} | {"render_report"}
    fast = ["rollout.seeds=[0]", "rollout.num_sequences=1", "rollout.ep_len=30",
            "eval_tasks.ep_len=30"]
    args = ["exp", "run", "-n", "lr3x", "-S", f"policy.lr={lr}"]
    for override in fast:
        args += ["-S", override]
    out = must(run_dvc(args, repo, timeout=DVC_TIMEOUT_S))
    assert stages_run(out) == expected, out
    assert "up to date" in must(run_dvc(STATUS, repo))
    params = yaml.safe_load((repo / "params.yaml").read_text())
    assert params["policy"]["lr"] == pytest.approx(lr)
    shown = json.loads(must(run_dvc(["exp", "show", "--json"], repo)))
    exps = [e for rev in shown for e in (rev.get("experiments") or [])]
    assert "lr3x" in {e.get("name") for e in exps}, shown
