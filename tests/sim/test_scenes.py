"""Tests of mowm.sim.scenes: the fixtures' positions per layout and scene names."""

from __future__ import annotations

import numpy as np
import pytest


def test_fixture_positions_follow_the_layout_and_joints() -> None:
    """Where the robot acts on each fixture: the knob moves with the slider, the handle with
    the drawer; the lightbulb sits at its switch, the LED at its button; scene names parse."""
    from mowm.sim.scenes import FIXTURES, SCENES, fixture_positions, scene_of

    a, b = SCENES["A"], SCENES["B"]
    closed = fixture_positions(a, np.zeros(24))
    assert closed.shape == (len(FIXTURES), 3)
    assert tuple(closed[1]) == pytest.approx(a.drawer_handle(0.0))
    assert tuple(closed[2]) == pytest.approx((a.button_x, a.button_y, 0.0))
    assert np.array_equal(closed[4], closed[3]) and np.array_equal(closed[5], closed[2])
    scene = np.zeros(24)
    scene[0], scene[1] = 0.1, 0.2
    moved = fixture_positions(a, scene)
    assert moved[0, 0] == pytest.approx(closed[0, 0] - 0.1)
    assert moved[1, 1] == pytest.approx(closed[1, 1] - 0.2)
    assert not np.allclose(fixture_positions(b, np.zeros(24)), closed)  # another layout
    assert [scene_of(n) for n in ("calvin_scene_A", "calvin_scene_D_dagger", "kitchen",
                                  "calvin_scene_AB")] == ["A", "D", None, None]
