"""Tests of the observation's lazily rendered images (mowm/sim/observation.py) and of the
env's use of them: rendered only when read, the same picture as an eager render, and an
error instead of a newer frame when read after the env stepped on."""

from __future__ import annotations

import numpy as np
import pytest

from mowm.config import ROOT, Params, load_params
from mowm.sim.observation import LazyImages, StaleObservation
from tests.sim.test_env import make_env


@pytest.fixture(scope="module")
def params() -> Params:
    return load_params(ROOT / "params.yaml")


def test_renders_on_first_read_and_caches() -> None:
    calls: list[str] = []
    clock = [0]
    imgs = LazyImages({"rgb_static": lambda: (calls.append("s"), np.ones((2, 2, 3)))[1]},
                      lambda: clock[0], 0)
    assert calls == [] and list(imgs) == ["rgb_static"] and len(imgs) == 1
    first = imgs["rgb_static"]
    assert imgs["rgb_static"] is first and calls == ["s"] and imgs.rendered == ("rgb_static",)
    clock[0] = 1  # a rendered image stays readable: it is the observation's own
    assert imgs["rgb_static"] is first
    with pytest.raises(KeyError):
        imgs["rgb_gripper"]


def test_unread_image_expires_when_the_clock_moves() -> None:
    clock = [3]
    imgs = LazyImages({"rgb_static": lambda: np.zeros((1, 1, 3))}, lambda: clock[0], 3)
    clock[0] = 4
    with pytest.raises(StaleObservation, match="rgb_static"):
        imgs["rgb_static"]


def test_env_images_are_lazy_and_match_an_eager_render(params: Params) -> None:
    env = make_env(params, gripper_camera=True, gripper_image_size=32)
    try:
        obs = env.step(np.zeros(7))[0]
        assert obs["rgb_obs"].rendered == ()  # stepping renders nothing
        eager = env.static_cam.render(env.pb)
        np.testing.assert_array_equal(obs["rgb_obs"]["rgb_static"], eager)
        assert obs["rgb_obs"].rendered == ("rgb_static",)
        stale = env.step(np.zeros(7))[0]
        env.step(np.zeros(7))
        with pytest.raises(StaleObservation):
            stale["rgb_obs"]["rgb_gripper"]
        fresh = env.get_obs()
        env.reset()
        with pytest.raises(StaleObservation):
            fresh["rgb_obs"]["rgb_static"]
    finally:
        env.close()
