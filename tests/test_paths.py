"""Tests of the artifact layout: every path a stage writes or reads, per profile."""

from __future__ import annotations

from pathlib import Path

from mowm import paths
from mowm.config import load_params

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = load_params(ROOT / "params.yaml")
SMOKE = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml")


def test_profile_separates_every_artifact() -> None:
    for fn in (paths.text_file, paths.tokens_root, paths.encoder_dir, paths.results_root):
        assert fn(DEFAULT) != fn(SMOKE), fn.__name__
    assert paths.policy_dir(DEFAULT, "concat") != paths.policy_dir(SMOKE, "concat")
    assert paths.eval_dir(DEFAULT, "mowm_concat", "D") != paths.eval_dir(SMOKE, "mowm_concat", "D")


def test_default_results_layout_matches_the_workflow() -> None:
    # the Snakefile's RESULTS and dvc.yaml's outs: results/ for default, results/<profile>/ else
    assert paths.results_root(DEFAULT) == Path("results")
    assert paths.results_root(SMOKE) == Path("results") / "smoke"
    assert paths.eval_dir(DEFAULT, "mowm_concat", "seen") == Path("results/eval/mowm_concat_seen")
    assert paths.eval_tasks_dir(SMOKE, "mowm_state") == Path("results/smoke/eval_tasks/mowm_state")
    assert paths.policy_dir(DEFAULT, "none") == Path("models/policy/default/none")
    assert paths.ckpt_dir("train_policy", SMOKE) == Path("checkpoints/train_policy/smoke")
