"""Physical states for symbolic ones: CALVIN's ``get_env_state_for_initial_condition``.

A symbolic state (``mowm.sim.sequences``: led, lightbulb, slider, drawer, a place per block)
becomes a ``scene_obs`` (24,) for one scene, with blocks at random non-overlapping spots of the
desk, in the shelf compartments or in the drawer, drawn from a seeded generator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from mowm.sim.assets import BLOCKS
from mowm.sim.scenes import Layout

SLIDER_LEFT_MARGIN = 0.03  # "left" stops short of the end, so moving right by 0.15 stays possible
DRAWER_OPEN = 0.18
SWITCH_ON = 0.075


def _table_spots(lay: Layout, n: int, rng: np.random.Generator, min_dist: float = 0.11):
    x0, x1, y0, y1 = lay.block_region
    for _ in range(1000):
        pts = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
        d = [np.linalg.norm(pts[i] - pts[j]) for i in range(n) for j in range(i + 1, n)]
        if not d or min(d) > min_dist:
            return pts
    raise RuntimeError("could not place blocks apart")


def scene_obs_for_state(state: Mapping[str, Any], lay: Layout,
                        rng: np.random.Generator) -> np.ndarray:
    """A ``scene_obs`` realising a symbolic (initial) state in scene ``lay``."""
    slider = lay.slider_range - SLIDER_LEFT_MARGIN if state["slider"] == "left" else 0.0
    drawer = DRAWER_OPEN if state["drawer"] == "open" else 0.0
    switch = SWITCH_ON if int(state["lightbulb"]) else 0.0
    out = [slider, drawer, 0.0, switch, float(state["lightbulb"]), float(state["led"])]
    keys = ("red_block", "blue_block", "pink_block")
    on_table = [k for k in keys if state[k] == "table"]
    spots = dict(zip(on_table, _table_spots(lay, len(on_table), rng), strict=False))
    for key, spec in zip(keys, BLOCKS, strict=False):
        h = spec.size[2]
        place = state[key]
        if place == "table":
            x, y = spots[key]
            pose = [x, y, h / 2, 0.0, 0.0, rng.uniform(-math.pi / 2, math.pi / 2)]
        elif place in ("slider_left", "slider_right"):
            x, y = lay.slider_compartment(place.split("_")[1])
            pose = [x + rng.uniform(-0.015, 0.015), y + rng.uniform(-0.01, 0.01),
                    lay.plank_z + h / 2, 0.0, 0.0, rng.uniform(-0.15, 0.15)]
        elif place == "drawer":
            x, y, z = lay.drawer_centre(drawer)
            pose = [x, lay.desk_front - drawer + 0.07, z + h / 2, 0.0, 0.0,
                    math.pi / 2 + rng.uniform(-0.15, 0.15)]
        else:
            raise ValueError(f"initial state: block {key} cannot start {place!r}")
        out += pose
    return np.array(out, dtype=np.float64)


def symbolic_state(env) -> dict[str, Any]:
    """Read the symbolic state back from a running env (for checks and chaining)."""
    lay = env.layout
    info = env.get_info()["scene_info"]
    table = env.table
    links = info["fixed_objects"]["table"]["links"]
    robot = env.robot.uid
    out: dict[str, Any] = {
        "led": env.lights["led"], "lightbulb": env.lights["lightbulb"],
        "slider": "left" if info["doors"]["base__slide"]["current_state"] > lay.slider_range / 2
        else "right",
        "drawer": "open" if info["doors"]["base__drawer"]["current_state"] > 0.1 else "closed",
    }
    uids = {o["uid"] for o in info["movable_objects"].values()}
    grasped = 0
    for name, obj in info["movable_objects"].items():
        key = name.split("_")[1] + "_block"
        contacts = {(c[2], c[4]) for c in obj["contacts"]}
        bodies = {c[0] for c in contacts}
        if robot in bodies and len(bodies) == 1:
            place, grasped = "grasped", 1
        elif (table, links["drawer_link"]) in contacts:
            place = "drawer"
        elif (table, links["plank_link"]) in contacts:
            x = obj["current_pos"][0]
            place = "slider_left" if x < lay.slider_x else "slider_right"
        elif bodies & (uids - {obj["uid"]}) and table not in bodies:
            place = "stacked_top"
        elif (table, -1) in contacts:
            place = "table"
        else:
            place = "unknown"
        out[key] = place
    for name, obj in info["movable_objects"].items():
        key = name.split("_")[1] + "_block"
        if out[key] == "table":
            below = {c[2] for c in obj["contacts"]} & (uids - {obj["uid"]})
            for n2, o2 in info["movable_objects"].items():
                if o2["uid"] in below and out[n2.split("_")[1] + "_block"] == "stacked_top":
                    out[key] = "stacked_bottom"
    out["grasped"] = grasped
    return out
