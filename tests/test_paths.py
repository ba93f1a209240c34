"""Tests of the artifact layout: every path a stage writes or reads, per profile."""

from __future__ import annotations

from pathlib import Path

from mowm import paths
from mowm.config import load_params

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = load_params(ROOT / "params.yaml")
SMOKE = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml")


def test_profile_separates_every_artifact() -> None:
    for fn in (paths.text_file, paths.tokens_root, paths.encoder_dir, paths.results_root,
               paths.clips_dir, paths.features_root, paths.pixel_viz_dir, paths.report_dir):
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
    assert paths.report_dir(DEFAULT) == Path("reports")
    assert paths.report_dir(SMOKE) == Path("reports/smoke")
    assert paths.features_dir(SMOKE, "training") == Path("data/features/smoke/training")
    assert paths.clips_split(DEFAULT, "validation") == Path("data/clips/default/validation")
    assert paths.agilex_eval_dir(DEFAULT, "none") == Path("results/eval_agilex/mowm_none")
    assert paths.pixel_viz_dir(SMOKE) == Path("results/visualize_pixel_wm/smoke")
    assert paths.sim_report_file(SMOKE) == Path("results/smoke/sim_report.md")


def test_the_rule_files_take_their_paths_from_this_module() -> None:
    # every artifact path of the Snakefile and workflow/rules is built by mowm.paths: none of
    # them joins a params root and the profile itself
    for f in [ROOT / "Snakefile", *sorted((ROOT / "workflow" / "rules").glob("*.smk"))]:
        text = f.read_text()
        for bad in ("/{PROFILE}\"", "['root']}/", "['out']}/", "== \"default\""):
            assert bad not in text, f"{f.name} builds a path itself ({bad})"
