"""The AgileX branch through the stages (smoke sizes): HDF5 episodes -> clips with 14-d,
30-step chunks -> text, encoder, tokens, both world models, features -> policies whose
offline action error is measured; the `state` variant, which needs a scene state, is refused."""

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
        + "".join(f"{s}: {{{k}: {tmp / s}}}\n" for s, k in roots.items() if s != "clips")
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
