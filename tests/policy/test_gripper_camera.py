"""CALVIN's gripper camera for the policy (policy.cameras: [rgb_gripper]): stored by the clips
(clips.cameras), read by the head in training and from the env's rgb_gripper at rollout, which
needs sim.gripper_camera (one error naming it otherwise)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mowm.config import Params
from tests.conftest import write_moving_square


def test_the_gripper_camera_trains_and_rolls_out(stage2: Params, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from mowm.data.clips import ClipDataset, preprocess
    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)
    for i, split in enumerate(("training", "validation")):
        write_moving_square(tmp_path / "calvin" / split, seed=i, gripper=True)
    clips = dataclasses.replace(stage2.clips, root=str(tmp_path / "clips"),
                                cameras=("rgb_gripper",))
    params = dataclasses.replace(stage2, clips=clips, policy=dataclasses.replace(
        stage2.policy, out=str(tmp_path / "policy"), cameras=("rgb_gripper",)))
    preprocess(params, source=str(tmp_path / "calvin"), progress=False)
    ds = ClipDataset(tmp_path / "clips" / "smoke" / "training")
    np.testing.assert_array_equal(ds.camera("rgb_gripper"), 255 - ds.frames)
    train_policy(params, "none", progress=False, track=False)
    load_policies()
    factory = POLICIES.get("mowm_none")
    for gripper in (False, True):
        run = dataclasses.replace(params, sim=dataclasses.replace(params.sim,
                                                                  gripper_camera=gripper))
        env = make_env(run, "D", render=True)
        try:
            planner = factory(env, run)
            assert planner.policy.cameras is not None
            obs = env.reset()
            if not gripper:
                with pytest.raises(ValueError, match="sim.gripper_camera"):
                    planner.step(obs, EVAL_ANNOTATIONS["open_drawer"])
                continue
            action = planner.step(obs, EVAL_ANNOTATIONS["open_drawer"])
            assert np.asarray(action).shape == (7,) and np.isfinite(action).all()
        finally:
            env.close()
