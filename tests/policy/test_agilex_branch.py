"""The AgileX branch through the stages (smoke sizes): HDF5 episodes -> clips with 14-d,
30-step chunks -> text, encoder, tokens, both world models, features -> policies whose
offline action error is measured; the `state` variant, which needs a scene state, is refused,
and so are `none` with the auxiliary object loss, whose targets are one, and the commanded
TCP pose (CALVIN's)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mowm.cli import main
from tests.conftest import ROOT
from tests.data.test_agilex import write_dataset


@pytest.fixture(scope="module")
def branch(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    tmp = tmp_path_factory.mktemp("agilex_branch")
    write_dataset(tmp / "agx")
    overlay = tmp / "o.yaml"
    roots = {"clips": "root", "text": "root", "tokens": "root", "pretrain_encoder": "out",
             "latent_wm": "out", "pixel_wm": "out", "features": "root", "policy": "out"}
    overlay.write_text(
        f"base: {{profile: agilex_smoke}}\ndata: {{format: agilex, root: {tmp / 'agx'}}}\n"
        f"clips: {{root: {tmp / 'clips'}, T: 3, interval: 10, stride: 2, image_size: 32}}\n"
        + "".join(f"{s}: {{{k}: {tmp / s}}}\n" for s, k in roots.items()
                  if s not in ("clips", "policy"))
        # as workflow/params/agilex.yaml: the commanded TCP pose and the front-end's
        # auxiliary targets (scene_obs) are CALVIN's
        + f"policy: {{out: {tmp / 'policy'}, commanded_pose: false, perception: {{}}}}\n"
        + f"tracking: {{uri: 'sqlite:///{tmp / 'mlflow.db'}'}}\n")
    args = ["--params", str(ROOT / "params.yaml"), "--params",
            str(ROOT / "workflow/params/smoke.yaml"), "--params", str(overlay)]
    assert main(["preprocess", *args, "--no-progress"]) == 0
    assert main(["embed-text", *args]) == 0
    for cmd in ("pretrain-encoder", "cache-tokens", "train-latent-wm", "train-pixel-wm",
                "cache-features"):
        assert main([cmd, *args, "--no-progress"]) == 0, cmd
    return tmp, args


def test_policies_train_on_joint_chunks(branch: tuple[Path, list[str]],
                                        capsys: pytest.CaptureFixture[str]) -> None:
    tmp, args = branch
    probe = json.loads((tmp / "pretrain_encoder" / "agilex_smoke" / "probe.json").read_text())
    assert probe["target"] == "robot_obs"  # no scene state: the probe reads the joints
    for variant in ("none", "concat"):
        assert main(["train-policy", "--variant", variant, *args, "--no-progress"]) == 0
        out = capsys.readouterr().out
        metrics = json.loads(out.strip().splitlines()[-1])
        assert metrics["action_mse"] > 0 and "gripper_acc" not in metrics
        cfg = json.loads((tmp / "policy" / "agilex_smoke" / variant / "model_config.json")
                         .read_text())
        assert json.dumps(cfg).count('"action_dim": 14') == 1 and '"chunk": 30' in json.dumps(cfg)
    assert main(["train-policy", "--variant", "state", *args, "--no-progress"]) == 1
    assert "reads scene_obs" in capsys.readouterr().err
    aux = tmp / "aux.yaml"  # the auxiliary object loss's targets are scene_obs too
    aux.write_text("policy: {perception: {keypoints: 4, aux_objects: 1.0}}\n")
    assert main(["train-policy", "--variant", "none", *args, "--params", str(aux),
                 "--no-progress"]) == 1
    assert "policy.perception.aux_objects" in capsys.readouterr().err
    assert not (tmp / "policy" / "agilex_smoke" / "none" / "model_config.json").read_text() \
        .count('"keypoints": 4')
    cmd = tmp / "cmd.yaml"  # the commanded TCP pose: CALVIN's, refused for joint targets
    cmd.write_text("policy: {commanded_pose: true}\n")
    assert main(["train-policy", "--variant", "none", *args, "--params", str(cmd),
                 "--no-progress"]) == 1
    assert "policy.commanded_pose" in capsys.readouterr().err


def test_eval_agilex_resumes_and_table3(branch: tuple[Path, list[str]],
                                        capsys: pytest.CaptureFixture[str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from mowm.config import load_params
    from mowm.report.table3 import render_table3

    tmp, args = branch
    monkeypatch.chdir(tmp)  # results/ and reports/ are relative to the working directory
    for variant in ("none", "concat"):  # trained by the test above, or here
        if not (tmp / "policy" / "agilex_smoke" / variant / "metrics.json").is_file():
            assert main(["train-policy", "--variant", variant, *args, "--no-progress"]) == 0
    ev = tmp / "ev.yaml"
    ev.write_text("agilex: {eval_seeds: [0, 1], eval_episodes: 1, ep_len: 8, image_size: 32, "
                  "tasks: [push_together]}\npolicy: {variants: [none, concat]}\n")
    eargs = [*args, "--params", str(ev)]
    for v in ("none", "concat"):
        assert main(["eval-agilex", "--variant", v, *eargs, "--no-progress"]) == 0
    out = tmp / "results" / "agilex_smoke" / "eval_agilex" / "mowm_none"
    s = json.loads((out / "results.json").read_text())
    assert s["episodes"] == 2 and [x["seed"] for x in s["seeds"]] == [0, 1]
    assert s["per_task"] == {"push_together": s["success"]} and s["machine"]["cpu"]
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 3  # header + one episode per seed
    # a rerun keeps the finished episodes; other settings are refused, the file untouched
    assert main(["eval-agilex", "--variant", "none", *eargs, "--no-progress"]) == 0
    assert (out / "results.jsonl").read_text().splitlines() == lines
    ev.write_text(ev.read_text().replace("ep_len: 8", "ep_len: 9"))
    assert main(["eval-agilex", "--variant", "none", *eargs, "--no-progress"]) == 1
    assert "another model or settings" in capsys.readouterr().err
    assert (out / "results.jsonl").read_text().splitlines() == lines
    ev.write_text(ev.read_text().replace("ep_len: 9", "ep_len: 8"))
    # two evaluations of one folder never interleave their episodes: the second fails at once
    from mowm.io import hold_lock

    lock = hold_lock(out / ".results.jsonl.lock", "a test holding the evaluation")
    try:
        assert main(["eval-agilex", "--variant", "none", *eargs, "--no-progress"]) == 1
        assert "another evaluation is writing it" in capsys.readouterr().err
    finally:
        lock.close()
    assert (out / "results.jsonl").read_text().splitlines() == lines
    # a user's own episodes (data.root is not agilex.root): Table 3 has the offline error only
    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml",
                         tmp / "o.yaml", ev)
    render_table3(params)
    text = (tmp / "reports" / "agilex_smoke" / "table3.md").read_text()
    assert "no simulator has their task" in text and "| `none` |" in text
    # the embedded table's data: the offline error beside these closed-loop results
    ev.write_text(ev.read_text().replace("agilex: {", f"agilex: {{root: {tmp / 'agx'}, "))
    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml",
                         tmp / "o.yaml", ev)
    r = render_table3(params)
    text = (tmp / "reports" / "agilex_smoke" / "table3.md").read_text()
    assert [row["variant"] for row in r["rows"]] == ["none", "concat"]
    assert "reports no numbers for its AgileX platform" in text and "| `concat` |" in text
    mse = r["rows"][0]["action_mse"]  # three significant digits: errors are ~1e-4 rad^2
    assert f"| {mse:.3g} |" in text and mse != float(f"{mse:.3f}")
    summary = json.loads((tmp / "reports" / "agilex_smoke" / "summary.json").read_text())
    assert summary["variants"]["none"]["seeds"] == [0, 1]


def test_wrist_cameras_train_and_roll_out(branch: tuple[Path, list[str]],
                                          capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """policy.cameras: the wrist cameras' tokens for the head, from clips that store them
    (clips.cameras), and the same cameras in the closed loop; clips without them are refused."""
    tmp, args = branch
    monkeypatch.chdir(tmp)
    cams = tmp / "cams.yaml"
    cams.write_text(f"policy: {{cameras: [rgb_left_wrist, rgb_right_wrist], camera_grid: 2, "
                    f"out: {tmp / 'policy_cams'}}}\n")
    assert main(["train-policy", "--variant", "none", *args, "--params", str(cams),
                 "--no-progress"]) == 1
    assert "clips.cameras" in capsys.readouterr().err  # the fixture's clips have none
    clips = tmp / "clips_cams.yaml"
    clips.write_text(f"clips: {{root: {tmp / 'clips_cams'}, cameras: [rgb_left_wrist, "
                     "rgb_right_wrist]}\n")
    cargs = [*args, "--params", str(clips), "--params", str(cams)]
    assert main(["preprocess", *cargs, "--no-progress"]) == 0
    assert main(["train-policy", "--variant", "none", *cargs, "--no-progress"]) == 0
    capsys.readouterr()
    cfg = json.loads((tmp / "policy_cams" / "agilex_smoke" / "none" / "model_config.json")
                     .read_text())
    assert cfg["cameras"] == ["rgb_left_wrist", "rgb_right_wrist"] and cfg["camera_grid"] == 2
    ev = tmp / "ev_cams.yaml"
    ev.write_text("agilex: {eval_seeds: [0], eval_episodes: 1, ep_len: 8, image_size: 32, "
                  "tasks: [push_together]}\n")
    assert main(["eval-agilex", "--variant", "none", *cargs, "--params", str(ev),
                 "--out", str(tmp / "ev_cams"), "--no-progress"]) == 0
    assert json.loads((tmp / "ev_cams" / "results.json").read_text())["episodes"] == 1
