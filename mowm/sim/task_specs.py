"""The catalogue of CALVIN's 34 tasks: each task's check and arguments (:data:`TASK_SPECS`,
exactly as CALVIN's ``conf/tasks/new_playtable_tasks.yaml``), their names and coarse families.
:class:`mowm.sim.tasks.Tasks` binds the specs to its check functions."""

from __future__ import annotations

BLOCKS: tuple[str, ...] = ("block_red", "block_blue", "block_pink")

TASK_SPECS: dict[str, tuple] = {
    # rotation (degrees around world z; negative = clockwise = "right")
    "rotate_red_block_right": ("rotate_object", "block_red", -60),
    "rotate_red_block_left": ("rotate_object", "block_red", 60),
    "rotate_blue_block_right": ("rotate_object", "block_blue", -60),
    "rotate_blue_block_left": ("rotate_object", "block_blue", 60),
    "rotate_pink_block_right": ("rotate_object", "block_pink", -60),
    "rotate_pink_block_left": ("rotate_object", "block_pink", 60),
    # pushing (metres along world x; +x = right when facing the table)
    "push_red_block_right": ("push_object", "block_red", 0.1, 0),
    "push_red_block_left": ("push_object", "block_red", -0.1, 0),
    "push_blue_block_right": ("push_object", "block_blue", 0.1, 0),
    "push_blue_block_left": ("push_object", "block_blue", -0.1, 0),
    "push_pink_block_right": ("push_object", "block_pink", 0.1, 0),
    "push_pink_block_left": ("push_object", "block_pink", -0.1, 0),
    # articulated furniture (relative joint displacement)
    "move_slider_left": ("move_door_rel", "base__slide", 0.15),
    "move_slider_right": ("move_door_rel", "base__slide", -0.15),
    "open_drawer": ("move_door_rel", "base__drawer", 0.12),
    "close_drawer": ("move_door_rel", "base__drawer", -0.12),
    # lifting
    "lift_red_block_table": ("lift_object", "block_red", 0.05, "table", "base_link"),
    "lift_red_block_slider": ("lift_object", "block_red", 0.03, "table", "plank_link"),
    "lift_red_block_drawer": ("lift_object", "block_red", 0.05, "table", "drawer_link"),
    "lift_blue_block_table": ("lift_object", "block_blue", 0.05, "table", "base_link"),
    "lift_blue_block_slider": ("lift_object", "block_blue", 0.03, "table", "plank_link"),
    "lift_blue_block_drawer": ("lift_object", "block_blue", 0.05, "table", "drawer_link"),
    "lift_pink_block_table": ("lift_object", "block_pink", 0.05, "table", "base_link"),
    "lift_pink_block_slider": ("lift_object", "block_pink", 0.03, "table", "plank_link"),
    "lift_pink_block_drawer": ("lift_object", "block_pink", 0.05, "table", "drawer_link"),
    # placing the currently held block
    "place_in_slider": ("place_object", "table", "plank_link"),
    "place_in_drawer": ("place_object", "table", "drawer_link"),
    # stacking
    "stack_block": ("stack_objects",),
    "unstack_block": ("unstack_objects",),
    # lights
    "turn_on_lightbulb": ("toggle_light", "lightbulb", 0, 1),
    "turn_off_lightbulb": ("toggle_light", "lightbulb", 1, 0),
    "turn_on_led": ("toggle_light", "led", 0, 1),
    "turn_off_led": ("toggle_light", "led", 1, 0),
    # pushing any block from the table top into the open drawer
    "push_into_drawer": ("push_object_into", BLOCKS, "table", "base_link", "table", "drawer_link"),
}

TASK_NAMES: tuple[str, ...] = tuple(TASK_SPECS)

CHECK_FUNCTIONS: frozenset[str] = frozenset(
    ("rotate_object", "push_object", "lift_object", "place_object", "push_object_into")
    + ("move_door_abs", "move_door_rel", "toggle_light", "stack_objects", "unstack_objects")
)
"""Names of the :class:`Tasks` check functions a spec may refer to."""

TASK_FAMILIES: tuple[str, ...] = (
    ("rotate", "push", "slider", "drawer", "lift_table", "lift_slider", "lift_drawer")
    + ("lights", "place", "push_into_drawer", "stack", "unstack")
)
"""Coarse task families returned by :func:`task_family`."""

_FAMILY_PREFIXES: tuple[tuple[str, str], ...] = (  # first matching prefix wins
    ("rotate_", "rotate"), ("push_into_drawer", "push_into_drawer"), ("push_", "push"),
    ("move_slider_", "slider"), ("open_drawer", "drawer"), ("close_drawer", "drawer"),
    ("place_in_", "place"), ("stack_block", "stack"), ("unstack_block", "unstack"),
    ("turn_", "lights"),
)


def task_family(name: str) -> str:
    """Return the family of a CALVIN task name (e.g. ``"lift_slider"``).

    Raises:
        KeyError: if ``name`` is not one of the 34 CALVIN tasks.
    """
    if name not in TASK_SPECS:
        raise KeyError(f"unknown CALVIN task {name!r}")
    if name.startswith("lift_"):
        return "lift_" + name.rsplit("_", 1)[1]
    for prefix, family in _FAMILY_PREFIXES:
        if name.startswith(prefix):
            return family
    raise KeyError(f"no family for task {name!r}")  # pragma: no cover


# --------------------------------------------------------------------------- helpers
