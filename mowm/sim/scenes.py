"""The four play-table scenes A, B, C, D.

As in CALVIN, the scenes share the robot, the blocks and the furniture, and differ in the desk's
colour and texture and in where the sliding door (slider), the drawer, the button and the switch
sit. D is held out: training data never comes from it.

World frame: z up, the desk top at z = 0, the robot base at the origin facing +y; x runs along
the desk (CALVIN's "left" is -x).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Layout:
    """Geometry of one scene (metres)."""

    name: str
    desk_rgba: tuple[float, float, float, float]
    desk_texture: str  # "plain" | "stripes" | "checker" | "noise"
    slider_x: float
    drawer_x: float
    button_x: float
    button_y: float
    switch_x: float
    switch_y: float
    light_x: float
    light_y: float
    desk_front: float = 0.22
    desk_size: tuple[float, float] = (1.0, 0.5)
    slider_y: float = 0.63
    slider_width: float = 0.44
    slider_depth: float = 0.16
    shelf_rim: float = 0.012
    slider_range: float = 0.30
    plank_z: float = 0.05
    lid_z: float = 0.19
    drawer_width: float = 0.22
    drawer_range: float = 0.24
    notch_depth: float = 0.08  # the desk top is cut back this far in front of the drawer
    switch_range: float = 0.08
    lid_rgba: tuple[float, float, float, float] = (0.45, 0.3, 0.18, 1.0)
    block_region: tuple[float, float, float, float] = (-0.27, 0.27, 0.30, 0.43)

    @property
    def lid_rgba_str(self) -> str:
        return " ".join(str(v) for v in self.lid_rgba)

    def slider_compartment(self, side: str) -> tuple[float, float]:
        """Centre (x, y) of the shelf compartment ``left`` or ``right``."""
        off = self.slider_width / 4
        return (self.slider_x - off if side == "left" else self.slider_x + off, self.slider_y)

    @property
    def knob_y(self) -> float:
        """y of the lid's handle knob (near the front of the shelf)."""
        return self.slider_y - self.slider_depth / 2 + 0.04

    def lid_x(self, state: float) -> float:
        """x of the lid centre for a slider joint state (the joint moves the lid towards -x)."""
        return self.slider_x + self.slider_width / 4 - state

    def drawer_centre(self, state: float) -> tuple[float, float, float]:
        """Centre of the drawer tray floor (top surface) for a drawer joint state."""
        return (self.drawer_x, self.desk_front + 0.12 - state, -0.12)

    def drawer_handle(self, state: float) -> tuple[float, float, float]:
        """Centre of the drawer's handle bar."""
        return (self.drawer_x, self.desk_front - 0.075 - state, -0.07)


SCENES: dict[str, Layout] = {
    "A": Layout("A", (0.78, 0.62, 0.45, 1.0), "plain", slider_x=-0.12, drawer_x=0.26,
                button_x=0.32, button_y=0.55, switch_x=0.22, switch_y=0.64,
                light_x=0.40, light_y=0.66),
    "B": Layout("B", (0.62, 0.68, 0.72, 1.0), "stripes", slider_x=0.12, drawer_x=-0.26,
                button_x=-0.30, button_y=0.55, switch_x=-0.40, switch_y=0.64,
                light_x=-0.42, light_y=0.52),
    "C": Layout("C", (0.55, 0.42, 0.3, 1.0), "checker", slider_x=-0.12, drawer_x=-0.26,
                button_x=0.26, button_y=0.63, switch_x=0.20, switch_y=0.52,
                light_x=0.42, light_y=0.64),
    "D": Layout("D", (0.82, 0.8, 0.74, 1.0), "noise", slider_x=0.12, drawer_x=0.26,
                button_x=-0.26, button_y=0.62, switch_x=-0.40, switch_y=0.53,
                light_x=-0.42, light_y=0.66),
}

FIXTURES = ("slider", "drawer", "button", "switch", "lightbulb", "led")  # scene_obs[0:6] order


def fixture_positions(layout: Layout, scene_obs: np.ndarray) -> np.ndarray:
    """[6, 3]: where the robot acts on each fixture of :data:`FIXTURES` in ``layout`` given
    CALVIN's ``scene_obs`` (its joint states move the slider's knob and the drawer's handle):
    the knob, the handle, the button, the switch, and for the lightbulb and the LED the switch
    and the button that turn them on."""
    button = (layout.button_x, layout.button_y, 0.0)
    switch = (layout.switch_x, layout.switch_y, 0.0)
    return np.array([(layout.lid_x(float(scene_obs[0])), layout.knob_y, layout.lid_z),
                     layout.drawer_handle(float(scene_obs[1])), button, switch, switch, button],
                    dtype=np.float32)


def scene_of(name: str) -> str | None:
    """The scene letter of a CALVIN ``scene_info`` name (``calvin_scene_A``, also with a
    suffix such as ``calvin_scene_A_dagger``), or None."""
    m = re.match(r"calvin_scene_([A-Z])(?:_|$)", name)
    return m.group(1) if m else None


TRAIN_SCENES = ("A", "B", "C")
HELDOUT_SCENES = ("D",)


def get_layout(name: str) -> Layout:
    """The layout of scene ``name`` (A, B, C or D)."""
    try:
        return SCENES[name]
    except KeyError:
        raise ValueError(f"unknown scene {name!r}; scenes are {sorted(SCENES)}") from None
