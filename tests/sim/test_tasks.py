"""Tests of the CALVIN task oracle on hand-built start/end info dicts."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mowm.sim.task_specs import TASK_FAMILIES, TASK_NAMES, TASK_SPECS, task_family
from mowm.sim.tasks import Tasks

ROBOT, TABLE = 1, 2
UIDS = {"block_red": 3, "block_blue": 4, "block_pink": 5}
LINKS = {"base_link": -1, "slide_link": 2, "plank_link": 3, "drawer_link": 4,
         "button_link": 5, "switch_link": 6}
TABLE_TOP = (TABLE, LINKS["base_link"])
PLANK = (TABLE, LINKS["plank_link"])
DRAWER = (TABLE, LINKS["drawer_link"])


def contact(body_a: int, body_b: int, link_b: int = -1) -> tuple:
    """A 14-field pybullet contact tuple from ``body_a`` to (``body_b``, ``link_b``)."""
    zero = (0.0, 0.0, 0.0)
    return (0, body_a, body_b, -1, link_b, zero, zero, (0.0, 0.0, 1.0), 0.0, 1.0,
            0.0, zero, 0.0, zero)


def quat(yaw_deg: float = 0.0, roll_deg: float = 0.0) -> tuple[float, ...]:
    """xyzw quaternion from roll (about x) and yaw (about z) in degrees."""
    return tuple(Rotation.from_euler("xyz", [roll_deg, 0.0, yaw_deg], degrees=True).as_quat())


def make_info(
    blocks: dict[str, dict[str, Any]] | None = None,
    robot_contacts: tuple = (),
    slide: float = 0.0,
    drawer: float = 0.0,
    lightbulb: int = 0,
    led: int = 0,
) -> dict[str, Any]:
    """Build a CALVIN-layout info dict.

    ``blocks`` maps a block name to overrides of ``pos``, ``orn``, ``touch`` (a
    list of (uid, link) pairs the block touches), ``lin_vel``, ``ang_vel``.
    Unlisted blocks rest on the table top, far apart.
    """
    blocks = blocks or {}
    movable = {}
    for i, (name, uid) in enumerate(UIDS.items()):
        spec = blocks.get(name, {})
        touch = spec.get("touch", [TABLE_TOP])
        movable[name] = {
            "uid": uid,
            "current_pos": tuple(spec.get("pos", (0.1 * i, -0.1, 0.46))),
            "current_orn": tuple(spec.get("orn", quat())),
            "current_lin_vel": tuple(spec.get("lin_vel", (0.0, 0.0, 0.0))),
            "current_ang_vel": tuple(spec.get("ang_vel", (0.0, 0.0, 0.0))),
            "contacts": tuple(contact(uid, b, link) for b, link in touch),
        }
    return {
        "robot_info": {
            "tcp_pos": (0.0, -0.2, 0.6), "tcp_orn": (np.pi, 0.0, 0.0),
            "gripper_opening_width": 0.08, "arm_joint_states": (0.0,) * 7,
            "gripper_action": 1, "uid": ROBOT,
            "contacts": tuple(contact(ROBOT, b, link) for b, link in robot_contacts),
        },
        "scene_info": {
            "fixed_objects": {"table": {"uid": TABLE, "links": dict(LINKS)}},
            "movable_objects": movable,
            "doors": {
                "base__slide": {"uid": TABLE, "joint_index": 0, "current_state": slide},
                "base__drawer": {"uid": TABLE, "joint_index": 1, "current_state": drawer},
            },
            "buttons": {"base__button": {"joint_state": 0.0, "logical_state": led}},
            "switches": {"base__switch": {"joint_state": 0.0, "logical_state": lightbulb}},
            "lights": {"lightbulb": {"logical_state": lightbulb}, "led": {"logical_state": led}},
        },
    }


@pytest.fixture(scope="module")
def oracle() -> Tasks:
    return Tasks()


HELD_RED = {"block_red": {"pos": (0.0, -0.1, 0.56), "touch": [(ROBOT, 9)]}}


def test_all_34_names(oracle: Tasks) -> None:
    assert len(TASK_NAMES) == 34 == oracle.num_tasks == len(set(TASK_NAMES))
    assert set(TASK_NAMES) == set(TASK_SPECS)
    assert {task_family(n) for n in TASK_NAMES} == set(TASK_FAMILIES)
    assert task_family("lift_blue_block_slider") == "lift_slider"
    assert task_family("push_into_drawer") == "push_into_drawer"
    assert task_family("push_red_block_left") == "push"
    assert task_family("turn_off_led") == "lights"
    with pytest.raises(KeyError):
        task_family("fly_away")


def test_no_change_solves_nothing(oracle: Tasks) -> None:
    info = make_info()
    assert oracle.get_task_info(info, copy.deepcopy(info)) == set()


def test_rotate_right_and_left(oracle: Tasks) -> None:
    start = make_info()
    right = make_info({"block_red": {"orn": quat(-70), "touch": [TABLE_TOP, (ROBOT, 9)]}})
    left = make_info({"block_red": {"orn": quat(70)}})
    assert oracle.get_task_info(start, right) == {"rotate_red_block_right"}
    assert oracle.get_task_info(start, left) == {"rotate_red_block_left"}
    small = make_info({"block_red": {"orn": quat(50)}})
    assert oracle.get_task_info(start, small) == set()


def test_rotate_refused_tilt_motion_or_in_air(oracle: Tasks) -> None:
    start = make_info()
    tilted = make_info({"block_red": {"orn": quat(70, roll_deg=40)}})
    assert "rotate_red_block_left" not in oracle.get_task_info(start, tilted)
    moved = make_info({"block_red": {"orn": quat(70), "pos": (0.15, -0.1, 0.46)}})
    assert "rotate_red_block_left" not in oracle.get_task_info(start, moved)
    in_hand = make_info({"block_red": {"orn": quat(70), "touch": [(ROBOT, 9)]}})
    assert "rotate_red_block_left" not in oracle.get_task_info(start, in_hand)


def test_push_left_right(oracle: Tasks) -> None:
    start = make_info({"block_blue": {"pos": (0.1, -0.1, 0.46)}})
    right = make_info({"block_blue": {"pos": (0.22, -0.1, 0.46), "touch": [TABLE_TOP, (ROBOT, 9)]}})
    left = make_info({"block_blue": {"pos": (-0.02, -0.1, 0.46)}})
    assert oracle.get_task_info(start, right) == {"push_blue_block_right"}
    assert oracle.get_task_info(start, left) == {"push_blue_block_left"}
    short = make_info({"block_blue": {"pos": (0.18, -0.1, 0.46)}})
    assert oracle.get_task_info(start, short) == set()


def test_push_with_lifted_block_not_counted(oracle: Tasks) -> None:
    start = make_info({"block_blue": {"pos": (0.1, -0.1, 0.46)}})
    carried = make_info({"block_blue": {"pos": (0.25, -0.1, 0.52), "touch": [(ROBOT, 9)]}})
    assert "push_blue_block_right" not in oracle.get_task_info(start, carried)
    # table top at start, only the drawer at the end: the start contact is not kept
    into_drawer = make_info({"block_blue": {"pos": (0.25, -0.1, 0.40), "touch": [DRAWER]}})
    assert "push_blue_block_right" not in oracle.get_task_info(start, into_drawer)
    with pytest.raises(ValueError):
        Tasks.push_object("block_blue", 0.1, 0.1, start_info=start, end_info=start)


@pytest.mark.parametrize(("surface", "task", "dz"), [
    (TABLE_TOP, "lift_pink_block_table", 0.06),
    (PLANK, "lift_pink_block_slider", 0.04),
    (DRAWER, "lift_pink_block_drawer", 0.06),
])
def test_lift_from_each_surface(oracle: Tasks, surface: tuple, task: str, dz: float) -> None:
    start = make_info({"block_pink": {"pos": (0.2, 0.0, 0.46), "touch": [surface, (ROBOT, 9)]}})
    end = make_info({"block_pink": {"pos": (0.2, 0.0, 0.46 + dz),
                                    "touch": [(ROBOT, 9), (ROBOT, 10)]}})
    assert oracle.get_task_info(start, end) == {task}


def test_lift_refused(oracle: Tasks) -> None:
    start = make_info({"block_pink": {"pos": (0.2, 0.0, 0.46)}})
    table_touch = make_info({"block_pink": {"pos": (0.2, 0.0, 0.52),
                                            "touch": [(ROBOT, 9), TABLE_TOP]}})
    assert "lift_pink_block_table" not in oracle.get_task_info(start, table_touch)
    not_held = make_info({"block_pink": {"pos": (0.2, 0.0, 0.52),
                                         "touch": [(UIDS["block_red"], -1)]}})
    assert "lift_pink_block_table" not in oracle.get_task_info(start, not_held)
    low = make_info({"block_pink": {"pos": (0.2, 0.0, 0.50), "touch": [(ROBOT, 9)]}})
    assert oracle.get_task_info(start, low) == set()
    # 0.04 m is enough from the slider (0.03) but not from the table (0.05)
    slider = make_info({"block_pink": {"pos": (0.2, 0.0, 0.46), "touch": [PLANK]}})
    up = make_info({"block_pink": {"pos": (0.2, 0.0, 0.50), "touch": [(ROBOT, 9)]}})
    assert oracle.get_task_info(slider, up) == {"lift_pink_block_slider"}


@pytest.mark.parametrize(("dest", "task"),
                         [(PLANK, "place_in_slider"), (DRAWER, "place_in_drawer")])
def test_place(oracle: Tasks, dest: tuple, task: str) -> None:
    start = make_info(HELD_RED, robot_contacts=((UIDS["block_red"], -1),))
    end = make_info({"block_red": {"touch": [dest]}})
    assert oracle.get_task_info(start, end) == {task}


def test_place_requires_exactly_one_held_object(oracle: Tasks) -> None:
    end = make_info({"block_red": {"touch": [DRAWER]}})
    nothing_held = make_info(HELD_RED)
    assert "place_in_drawer" not in oracle.get_task_info(nothing_held, end)
    two = make_info(HELD_RED, robot_contacts=((UIDS["block_red"], -1), (UIDS["block_blue"], -1)))
    assert "place_in_drawer" not in oracle.get_task_info(two, end)
    robot_on_table = make_info(HELD_RED, robot_contacts=((TABLE, -1),))
    assert "place_in_drawer" not in oracle.get_task_info(robot_on_table, end)
    # block still resting on the table while grasped: not a "held" block
    resting = make_info({"block_red": {"touch": [TABLE_TOP, (ROBOT, 9)]}},
                        robot_contacts=((UIDS["block_red"], -1),))
    assert "place_in_drawer" not in oracle.get_task_info(resting, end)
    # still holding it at the end
    start = make_info(HELD_RED, robot_contacts=((UIDS["block_red"], -1),))
    still = make_info({"block_red": {"touch": [DRAWER, (ROBOT, 9)]}},
                      robot_contacts=((UIDS["block_red"], -1),))
    assert "place_in_drawer" not in oracle.get_task_info(start, still)


def test_stack_and_unstack(oracle: Tasks) -> None:
    start = make_info(HELD_RED, robot_contacts=((UIDS["block_red"], -1),))
    on_blue = {"block_red": {"pos": (0.1, -0.1, 0.51), "touch": [(UIDS["block_blue"], -1)]}}
    stacked = make_info(on_blue)
    assert oracle.get_task_info(start, stacked) == {"stack_block"}
    fast = make_info({"block_red": {**on_blue["block_red"], "lin_vel": (0.0, 0.0, -1.5)}})
    assert "stack_block" not in oracle.get_task_info(start, fast)
    gripping = make_info({"block_red": {**on_blue["block_red"],
                                        "touch": [(UIDS["block_blue"], -1), (ROBOT, 9)]}})
    assert "stack_block" not in oracle.get_task_info(start, gripping)
    # unstack: from only-blocks contact to no block contact
    lifted_off = make_info({"block_red": {"pos": (0.1, -0.1, 0.6), "touch": [(ROBOT, 9)]}})
    assert "unstack_block" in oracle.get_task_info(stacked, lifted_off)
    assert "unstack_block" not in oracle.get_task_info(fast, lifted_off)
    partly_on_table = make_info({"block_red": {"touch": [(UIDS["block_blue"], -1), TABLE_TOP]}})
    assert "unstack_block" not in oracle.get_task_info(partly_on_table, lifted_off)


def test_doors_relative(oracle: Tasks) -> None:
    assert oracle.get_task_info(make_info(slide=0.0), make_info(slide=0.2)) == {"move_slider_left"}
    assert oracle.get_task_info(make_info(slide=0.28),
                                make_info(slide=0.1)) == {"move_slider_right"}
    assert oracle.get_task_info(make_info(slide=0.0), make_info(slide=0.14)) == set()
    assert oracle.get_task_info(make_info(drawer=0.0), make_info(drawer=0.13)) == {"open_drawer"}
    assert oracle.get_task_info(make_info(drawer=0.22), make_info(drawer=0.05)) == {"close_drawer"}
    assert oracle.get_task_info(make_info(drawer=0.1), make_info(drawer=0.2)) == set()
    # a 1-element array as joint state is accepted too
    assert Tasks.move_door_rel("base__drawer", 0.12, make_info(drawer=np.array([0.0])),
                               make_info(drawer=np.array([0.2])))


def test_lights(oracle: Tasks) -> None:
    off, on = make_info(lightbulb=0), make_info(lightbulb=1)
    assert oracle.get_task_info(off, on) == {"turn_on_lightbulb"}
    assert oracle.get_task_info(on, off) == {"turn_off_lightbulb"}
    assert oracle.get_task_info(make_info(led=0), make_info(led=1)) == {"turn_on_led"}
    assert oracle.get_task_info(make_info(led=1), make_info(led=0)) == {"turn_off_led"}
    assert oracle.get_task_info(make_info(led=1), make_info(led=1)) == set()


def test_push_into_drawer(oracle: Tasks) -> None:
    start = make_info()
    end = make_info({"block_blue": {"pos": (0.1, -0.2, 0.35), "touch": [DRAWER]}})
    assert oracle.get_task_info(start, end) == {"push_into_drawer"}
    # calvin_env's code lets the gripper still touch the pushed block at the end; strict does not
    touched = make_info({"block_blue": {"pos": (0.1, -0.2, 0.35), "touch": [DRAWER, (ROBOT, 9)]}})
    assert "push_into_drawer" in oracle.get_task_info(start, touched)
    assert "push_into_drawer" not in Tasks(oracle="strict").get_task_info(start, touched)
    assert Tasks(oracle="strict").get_task_info(start, end) == {"push_into_drawer"}
    # a robot contact at the start fails in both readings (the block touches more than its source)
    held = make_info({"block_blue": {"touch": [TABLE_TOP, (ROBOT, 9)]}})
    for reading in ("calvin", "strict"):
        assert "push_into_drawer" not in Tasks(oracle=reading).get_task_info(held, end)
    with pytest.raises(ValueError, match="sim.oracle"):
        Tasks(oracle="lenient")
    from_slider = make_info({"block_blue": {"touch": [PLANK]}})
    assert "push_into_drawer" not in oracle.get_task_info(from_slider, end)
    # at the start the block must touch the table top and nothing else
    leaning = make_info({"block_blue": {"touch": [TABLE_TOP, (UIDS["block_red"], -1)]}})
    assert "push_into_drawer" not in oracle.get_task_info(leaning, end)


def test_task_filter_and_custom_specs(oracle: Tasks) -> None:
    start, end = make_info(led=0, drawer=0.0), make_info(led=1, drawer=0.2)
    assert oracle.get_task_info(start, end) == {"turn_on_led", "open_drawer"}
    only_drawer = oracle.get_task_info_for_set(start, end, {"open_drawer", "close_drawer"})
    assert only_drawer == {"open_drawer"}
    small = Tasks({"open_a_bit": ("move_door_rel", "base__drawer", 0.05)})
    assert small.get_task_info(start, end) == {"open_a_bit"}
    assert small.task_to_id == {"open_a_bit": 0}
    with pytest.raises(ValueError):
        Tasks({"bad": ("get_task_info",)})
