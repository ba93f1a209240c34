"""CALVIN task oracle: detect which of the 34 CALVIN tasks a transition solved.

A task is a predicate over two info dicts (``start_info`` at the moment the
instruction was issued, ``end_info`` now). The info layout is CALVIN's:
``robot_info`` (``uid``, ``contacts`` ...) and ``scene_info`` (``fixed_objects``,
``movable_objects``, ``doors``, ``buttons``, ``switches``, ``lights``).

Each entry of :data:`~mowm.sim.task_specs.TASK_SPECS` is ``(check_function_name, *args)`` exactly as
CALVIN's ``conf/tasks/new_playtable_tasks.yaml``; :class:`Tasks` binds the
arguments to the static check functions below, which follow the semantics of
CALVIN's ``envs/tasks.py``. Contact tuples are pybullet's 14-field tuples
returned by ``p.getContactPoints(bodyA=uid)``; field 2 is the other body's uid
and field 4 the other body's link index. Quaternions are xyzw (pybullet order).

Where calvin_env's code and its docstrings disagree, the oracle follows the code (the behaviour
every published CALVIN number was measured with); ``ORACLES`` names the readings:

* ``calvin`` (the default): ``push_object_into`` says "the robot may neither touch the object at
  start nor end", but tests ``robot_uid not in`` a set of (uid, link) pairs, which never holds
  the bare uid, so the rule never fires. The object must still touch only the source at the start
  (so a robot contact there fails), while at the end the gripper may still touch it.
* ``strict``: the docstring's reading, no robot contact at the start or at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from functools import partial
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mowm.sim.task_specs import CHECK_FUNCTIONS, TASK_SPECS

Info = Mapping[str, Any]
ORACLES = ("calvin", "strict")
"""The oracle's readings of calvin_env (the module docstring): ``sim.oracle`` picks one."""


def _other_uids(contacts: Iterable[tuple]) -> set[int]:
    """Uids of the bodies touched in a list of contact tuples (field 2)."""
    return {int(c[2]) for c in contacts}


def _other_body_links(contacts: Iterable[tuple]) -> set[tuple[int, int]]:
    """(uid, link index) pairs of the touched bodies (fields 2 and 4)."""
    return {(int(c[2]), int(c[4])) for c in contacts}


def _scalar(value: Any) -> float:
    """Joint states may come as a float or a 1-element sequence; return a float."""
    return float(np.asarray(value, dtype=float).reshape(-1)[0])


def _obj(info: Info, name: str) -> Mapping[str, Any]:
    return info["scene_info"]["movable_objects"][name]


def _fixed_uid(info: Info, body: str) -> int:
    return int(info["scene_info"]["fixed_objects"][body]["uid"])


def _fixed_link(info: Info, body: str, link: str) -> int:
    return int(info["scene_info"]["fixed_objects"][body]["links"][link])


# --------------------------------------------------------------------------- oracle


class Tasks:
    """CALVIN task oracle built from a ``{name: (function, *args)}`` spec table."""

    def __init__(self, specs: Mapping[str, tuple] = TASK_SPECS, oracle: str = "calvin") -> None:
        """Bind each spec's arguments to the named static check function; ``oracle`` is one of
        :data:`ORACLES` (``strict`` also forbids the robot's contact at the end of
        ``push_object_into``)."""
        if oracle not in ORACLES:
            raise ValueError(f"sim.oracle: {oracle!r} is not one of {'|'.join(ORACLES)}")
        self.oracle = oracle
        self.tasks: dict[str, Callable[..., bool]] = {}
        for name, spec in specs.items():
            fn_name = spec[0] if spec else None
            if fn_name not in CHECK_FUNCTIONS:
                raise ValueError(f"task {name!r}: unknown check function in spec {spec!r}")
            extra = {"strict": True} if fn_name == "push_object_into" and oracle == "strict" \
                else {}
            self.tasks[name] = partial(getattr(Tasks, fn_name), *spec[1:], **extra)
        self.task_to_id: dict[str, int] = {n: i for i, n in enumerate(self.tasks)}
        self.id_to_task: dict[int, str] = {i: n for n, i in self.task_to_id.items()}

    @property
    def num_tasks(self) -> int:
        """Number of registered tasks."""
        return len(self.tasks)

    def get_task_info(self, start_info: Info, end_info: Info) -> set[str]:
        """Return the names of all tasks solved between ``start_info`` and ``end_info``."""
        return {n for n, fn in self.tasks.items() if fn(start_info=start_info, end_info=end_info)}

    def get_task_info_for_set(
        self, start_info: Info, end_info: Info, task_filter: Iterable[str]
    ) -> set[str]:
        """Like :meth:`get_task_info` but only evaluates the tasks in ``task_filter``."""
        wanted = set(task_filter)
        return {
            n
            for n, fn in self.tasks.items()
            if n in wanted and fn(start_info=start_info, end_info=end_info)
        }

    # ------------------------------------------------------------------ checks

    @staticmethod
    def rotate_object(
        obj_name: str, z_degrees: float, x_y_threshold: float = 30, z_threshold: float = 180,
        movement_threshold: float = 0.1, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the object turned past ``z_degrees`` about world z without tipping.

        The relative rotation ``end * start^-1`` is decomposed into extrinsic xyz
        euler angles; |x| and |y| must stay below ``x_y_threshold``. Positive
        ``z_degrees`` means counter-clockwise (left), negative clockwise (right).
        The object may not have moved more than ``movement_threshold`` metres and
        must, at the end, touch something other than the robot (i.e. rest on a
        surface rather than dangle in the gripper).
        """
        start, end = _obj(start_info, obj_name), _obj(end_info, obj_name)
        q0 = Rotation.from_quat(start["current_orn"])
        rel = Rotation.from_quat(end["current_orn"]) * q0.inv()
        x, y, z = rel.as_euler("xyz", degrees=True)
        shift = np.asarray(end["current_pos"], float) - np.asarray(start["current_pos"], float)
        if np.linalg.norm(shift) > movement_threshold:
            return False
        robot_uid = int(start_info["robot_info"]["uid"])
        if not _other_uids(end["contacts"]) - {robot_uid}:
            return False
        upright = abs(x) < x_y_threshold and abs(y) < x_y_threshold
        if z_degrees > 0:
            return bool(z_degrees < z < z_threshold and upright)
        return bool(z_degrees > z > -z_threshold and upright)

    @staticmethod
    def push_object(
        obj_name: str, x_direction: float, y_direction: float, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the object slid more than the signed distance along x (or y).

        Exactly one of ``x_direction``/``y_direction`` must be non-zero. The
        object must have non-robot contacts at start and end, and every
        non-robot (body, link) it touched at the start must still be touched at
        the end, so a lifted-and-carried block does not count as pushed.
        """
        if x_direction * y_direction != 0 or x_direction + y_direction == 0:
            raise ValueError("push_object needs exactly one non-zero direction")
        start, end = _obj(start_info, obj_name), _obj(end_info, obj_name)
        diff = np.asarray(end["current_pos"], float) - np.asarray(start["current_pos"], float)
        robot_uid = int(start_info["robot_info"]["uid"])
        start_c = {c for c in _other_body_links(start["contacts"]) if c[0] != robot_uid}
        end_c = {c for c in _other_body_links(end["contacts"]) if c[0] != robot_uid}
        if not (start_c and end_c and start_c <= end_c):
            return False
        if x_direction > 0:
            return bool(diff[0] > x_direction)
        if x_direction < 0:
            return bool(diff[0] < x_direction)
        if y_direction > 0:
            return bool(diff[1] > y_direction)
        return bool(diff[1] < y_direction)

    @staticmethod
    def lift_object(
        obj_name: str, z_direction: float, surface_body: str | None = None,
        surface_link: str | None = None, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the robot alone holds the object, raised by more than ``z_direction``.

        At the end the object's only contact must be the robot. If a surface is
        given, the object must have touched it at the start: the body uid only
        when ``surface_link`` is None, else the exact (uid, link) pair.
        """
        if z_direction <= 0:
            raise ValueError("lift_object needs a positive z_direction")
        start, end = _obj(start_info, obj_name), _obj(end_info, obj_name)
        dz = float(end["current_pos"][2]) - float(start["current_pos"][2])
        robot_uid = int(start_info["robot_info"]["uid"])
        end_c = _other_uids(end["contacts"])
        on_surface = True
        if surface_body and surface_link is None:
            on_surface = _fixed_uid(start_info, surface_body) in _other_uids(start["contacts"])
        elif surface_body and surface_link:
            link = _fixed_link(start_info, surface_body, surface_link)
            pair = (_fixed_uid(start_info, surface_body), link)
            on_surface = pair in _other_body_links(start["contacts"])
        return bool(dz > z_direction and robot_uid in end_c and len(end_c) == 1 and on_surface)

    @staticmethod
    def place_object(
        dest_body: str, dest_link: str | None = None, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the block held at the start now rests on ``dest_body``/``dest_link``.

        At the start the robot must touch exactly one body, a movable object
        whose only contact is the robot (it is held in the air). At the end the
        robot must have let go of it and it must touch the destination.
        """
        robot_uid = int(start_info["robot_info"]["uid"])
        robot_start = _other_uids(start_info["robot_info"]["contacts"])
        robot_end = _other_uids(end_info["robot_info"]["contacts"])
        if len(robot_start) != 1:
            return False
        (obj_uid,) = robot_start
        if obj_uid in robot_end:
            return False
        movables = start_info["scene_info"]["movable_objects"]
        names = [k for k, v in movables.items() if int(v["uid"]) == obj_uid]
        if len(names) != 1:
            return False
        obj_start_c = _other_uids(_obj(start_info, names[0])["contacts"])
        if not (robot_uid in obj_start_c and len(obj_start_c) == 1):
            return False
        end_contacts = _obj(end_info, names[0])["contacts"]
        dest_uid = _fixed_uid(end_info, dest_body)
        if dest_link is None:
            return dest_uid in _other_uids(end_contacts)
        dest_link_id = _fixed_link(end_info, dest_body, dest_link)
        return (dest_uid, dest_link_id) in _other_body_links(end_contacts)

    @staticmethod
    def push_object_into(
        obj_name: str | Iterable[str], src_body: str, src_link: str, dest_body: str,
        dest_link: str, start_info: Info | None = None, end_info: Info | None = None,
        strict: bool = False,
    ) -> bool:
        """True if the object (any of them, for a list) moved from the source to the destination.

        The object must touch only the source (body, link) at the start and touch the
        destination at the end. ``strict``: the robot may touch it at neither time (calvin_env's
        docstring); otherwise, as calvin_env's code computes it, the robot may touch it at the
        end (the module docstring).
        """
        if not isinstance(obj_name, str):
            return any(
                Tasks.push_object_into(
                    o, src_body, src_link, dest_body, dest_link, start_info, end_info, strict
                )
                for o in obj_name
            )
        robot_uid = int(start_info["robot_info"]["uid"])
        src = (_fixed_uid(start_info, src_body), _fixed_link(start_info, src_body, src_link))
        dest = (_fixed_uid(end_info, dest_body), _fixed_link(end_info, dest_body, dest_link))
        start_c = _other_body_links(_obj(start_info, obj_name)["contacts"])
        end_c = _other_body_links(_obj(end_info, obj_name)["contacts"])
        touched_by_robot = strict and robot_uid in {uid for uid, _ in start_c | end_c}
        return bool(not touched_by_robot and len(start_c) == 1 and src in start_c and dest in end_c)

    @staticmethod
    def move_door_abs(
        joint_name: str, start_threshold: float, end_threshold: float,
        start_info: Info | None = None, end_info: Info | None = None,
    ) -> bool:
        """True if the joint went from beyond ``start_threshold`` to beyond ``end_threshold``."""
        s = _scalar(start_info["scene_info"]["doors"][joint_name]["current_state"])
        e = _scalar(end_info["scene_info"]["doors"][joint_name]["current_state"])
        if start_threshold < end_threshold:
            return s < start_threshold < end_threshold < e
        if start_threshold > end_threshold:
            return s > start_threshold > end_threshold > e
        raise ValueError("move_door_abs needs distinct thresholds")

    @staticmethod
    def move_door_rel(
        joint_name: str, threshold: float, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the joint moved by more than the signed ``threshold`` (same sign)."""
        s = _scalar(start_info["scene_info"]["doors"][joint_name]["current_state"])
        e = _scalar(end_info["scene_info"]["doors"][joint_name]["current_state"])
        delta = e - s
        return 0 < threshold < delta or 0 > threshold > delta

    @staticmethod
    def toggle_light(
        light_name: str, start_state: int, end_state: int, start_info: Info | None = None,
        end_info: Info | None = None,
    ) -> bool:
        """True if the light's logical state went from ``start_state`` to ``end_state``."""
        lights_s = start_info["scene_info"]["lights"]
        lights_e = end_info["scene_info"]["lights"]
        return bool(
            lights_s[light_name]["logical_state"] == start_state
            and lights_e[light_name]["logical_state"] == end_state
        )

    @staticmethod
    def _slow(obj: Mapping[str, Any], max_vel: float) -> bool:
        """All linear and angular velocity components are below ``max_vel``."""
        return bool(
            np.all(np.abs(np.asarray(obj["current_lin_vel"], float)) < max_vel)
            and np.all(np.abs(np.asarray(obj["current_ang_vel"], float)) < max_vel)
        )

    @staticmethod
    def stack_objects(
        max_vel: float = 1, start_info: Info | None = None, end_info: Info | None = None
    ) -> bool:
        """True if some block that touched no block at the start now rests only on blocks.

        At the end the block must touch at least one block and nothing else (not
        the robot, not the table), and move slower than ``max_vel`` per component.
        """
        movables = start_info["scene_info"]["movable_objects"]
        block_uids = {int(o["uid"]) for o in movables.values()}
        for name in movables:
            start_c = _other_uids(_obj(start_info, name)["contacts"])
            end_obj = _obj(end_info, name)
            end_c = _other_uids(end_obj["contacts"])
            landed = (block_uids & end_c) and not (end_c - block_uids)
            if not (block_uids & start_c) and landed and Tasks._slow(end_obj, max_vel):
                return True
        return False

    @staticmethod
    def unstack_objects(
        max_vel: float = 1, start_info: Info | None = None, end_info: Info | None = None
    ) -> bool:
        """True if a block that rested only on blocks at the start touches no block at the end.

        The start velocity of that block must be below ``max_vel`` per component
        (it was a settled stack, not a block falling past another one).
        """
        movables = start_info["scene_info"]["movable_objects"]
        block_uids = {int(o["uid"]) for o in movables.values()}
        for name in movables:
            start_obj = _obj(start_info, name)
            start_c = _other_uids(start_obj["contacts"])
            end_c = _other_uids(_obj(end_info, name)["contacts"])
            stacked = (block_uids & start_c) and not (start_c - block_uids)
            if stacked and not (block_uids & end_c) and Tasks._slow(start_obj, max_vel):
                return True
        return False
