"""Generated URDF assets of the play table: the desk with its articulated furniture, the blocks,
and a Franka Panda whose visual meshes can be swapped for cheaper shapes.

Nothing is downloaded: the Panda comes from ``pybullet_data`` and everything else is written
here, into a per-process cache directory, from the numbers of a :class:`~mowm.sim.scenes.Layout`.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pybullet_data

from mowm.sim.scenes import Layout

PANDA_VISUALS = ("mesh", "collision", "box")


def _cache_dir() -> Path:
    d = Path(tempfile.gettempdir()) / f"mowm-assets-{os.getuid()}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _write(name: str, text: str) -> str:
    """Write ``text`` to a content-addressed file (so concurrent workers never clash).

    One element per line: pybullet's URDF parser fails on some very long lines."""
    text = text.replace("><", ">\n<")
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = _cache_dir() / f"{name}-{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)


def _obj_bounds(path: Path) -> tuple[list[float], list[float]]:
    lo, hi = [1e9] * 3, [-1e9] * 3
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            xyz = [float(v) for v in line.split()[1:4]]
            lo = [min(a, b) for a, b in zip(lo, xyz, strict=False)]
            hi = [max(a, b) for a, b in zip(hi, xyz, strict=False)]
    return lo, hi


def panda_urdf(visual: str = "collision") -> str:
    """The Panda URDF with its visual geometry chosen by ``visual``.

    ``mesh``: the original high-poly visual meshes (slow to render);
    ``collision``: the low-poly collision meshes drawn as visuals;
    ``box``: one box per link, the collision mesh's bounding box (fastest).
    """
    if visual not in PANDA_VISUALS:
        raise ValueError(f"sim.robot_visual: {visual!r} is not one of {PANDA_VISUALS}")
    root = Path(pybullet_data.getDataPath()) / "franka_panda"
    text = (root / "panda.urdf").read_text()
    text = text.replace("package://meshes/", f"{root}/meshes/")
    if visual == "mesh":
        return _write("panda-mesh", text)

    def swap(match: re.Match[str]) -> str:
        block = match.group(0)
        mesh = re.search(r'filename="([^"]+)"', block)
        if mesh is None:
            return block
        coll = Path(mesh.group(1).replace("/visual/", "/collision/"))
        if visual == "collision":
            return block.replace(mesh.group(1), str(coll))
        lo, hi = _obj_bounds(coll)
        size = " ".join(f"{h - lo_:.4f}" for lo_, h in zip(lo, hi, strict=False))
        centre = " ".join(f"{(h + lo_) / 2:.4f}" for lo_, h in zip(lo, hi, strict=False))
        rpy = re.search(r'<origin rpy="([^"]+)"', block)
        origin = f'<origin rpy="{rpy.group(1) if rpy else "0 0 0"}" xyz="{centre}"/>'
        geom = re.sub(r"<origin[^>]*/>", "", block)
        geom = re.sub(r"<mesh[^>]*/>", f'<box size="{size}"/>', geom)
        return geom.replace("<visual>", f"<visual>\n      {origin}", 1)

    text = re.sub(r"<visual>.*?</visual>", swap, text, flags=re.S)
    return _write(f"panda-{visual}", text)


@dataclass(frozen=True)
class BlockSpec:
    """A block: CALVIN's three blocks differ in shape and colour."""

    name: str
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    mass: float = 0.08


BLOCKS: tuple[BlockSpec, ...] = (
    BlockSpec("block_red", (0.045, 0.045, 0.045), (0.85, 0.12, 0.12, 1.0)),
    BlockSpec("block_blue", (0.062, 0.032, 0.032), (0.15, 0.3, 0.9, 1.0)),
    BlockSpec("block_pink", (0.06, 0.042, 0.032), (0.95, 0.45, 0.75, 1.0)),
)


def _mat(rgba: str) -> str:
    return "c" + hashlib.md5(rgba.encode()).hexdigest()[:8]


def _box(size: tuple[float, float, float], xyz: tuple[float, float, float], rgba: str,
         collide: bool = True) -> str:
    """A box link element: visual, plus collision unless ``collide`` is False."""
    s = " ".join(f"{v:.4f}" for v in size)
    o = " ".join(f"{v:.4f}" for v in xyz)
    geom = f'<origin xyz="{o}"/><geometry><box size="{s}"/></geometry>'
    out = (f'<visual>{geom}<material name="{_mat(rgba)}"><color rgba="{rgba}"/></material>'
           '</visual>')
    return out + (f"<collision>{geom}</collision>" if collide else "")


def _vbox(size: tuple[float, float, float], xyz: tuple[float, float, float], rgba: str) -> str:
    """Visual-only box (no collision)."""
    return _box(size, xyz, rgba, collide=False)


def _inertial(mass: float) -> str:
    return (
        f'<inertial><mass value="{mass}"/>'
        '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>'
    )


def block_urdf(spec: BlockSpec) -> str:
    """URDF of one block (a box with CALVIN's colour)."""
    rgba = " ".join(str(v) for v in spec.rgba)
    sx, sy, sz = spec.size
    ixx = spec.mass * (sy**2 + sz**2) / 12
    iyy = spec.mass * (sx**2 + sz**2) / 12
    izz = spec.mass * (sx**2 + sy**2) / 12
    text = (
        f'<?xml version="1.0"?><robot name="{spec.name}"><link name="base_link">'
        f'<contact><lateral_friction value="1.0"/><rolling_friction value="0.0001"/>'
        f'<spinning_friction value="0.001"/></contact>'
        f'<inertial><mass value="{spec.mass}"/><inertia ixx="{ixx:.3e}" ixy="0" ixz="0" '
        f'iyy="{iyy:.3e}" iyz="0" izz="{izz:.3e}"/></inertial>'
        f'{_box(spec.size, (0, 0, 0), rgba)}</link></robot>'
    )
    return _write(spec.name, text)


def _link(name: str, body: str, mass: float = 0.5) -> str:
    return f'<link name="{name}">{_inertial(mass)}{body}</link>'


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple, axis: str = "1 0 0",
           lo: float = 0.0, hi: float = 0.0) -> str:
    o = " ".join(f"{v:.4f}" for v in xyz)
    lim = f'<limit lower="{lo}" upper="{hi}" effort="100" velocity="1"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{o}"/><axis xyz="{axis}"/>{lim}</joint>'
    )


def table_urdf(lay: Layout) -> str:
    """The desk as one articulated body with CALVIN's link and joint names.

    Links: ``base_link`` (desk top, legs, cabinet walls), ``plank_link`` (the slider shelf
    floor), ``slide_link`` (sliding lid, joint ``base__slide``), ``drawer_link`` (joint
    ``base__drawer``), ``button_link`` (``base__button``), ``switch_link`` (``base__switch``),
    ``led_link`` and ``light_link`` (the two lights, recoloured by the env).
    """
    wood = " ".join(str(v) for v in lay.desk_rgba)
    dark = "0.25 0.22 0.2 1"
    grey = "0.6 0.6 0.62 1"
    t = lay
    hx, hy = t.desk_size[0] / 2, t.desk_size[1] / 2
    cy = t.desk_front + hy
    # desk top, with a notch in front of the drawer so the hand can reach into the open drawer
    nx0, nx1 = t.drawer_x - t.drawer_width / 2 - 0.06, t.drawer_x + t.drawer_width / 2 + 0.06
    back = t.desk_front + t.notch_depth
    base = [
        _box((nx0 + hx, t.desk_size[1], 0.04), ((nx0 - hx) / 2, cy, -0.02), wood),
        _box((hx - nx1, t.desk_size[1], 0.04), ((nx1 + hx) / 2, cy, -0.02), wood),
        _box((nx1 - nx0, t.desk_size[1] - t.notch_depth, 0.04),
             ((nx0 + nx1) / 2, (back + t.desk_front + t.desk_size[1]) / 2, -0.02), wood),
    ]
    for sx in (-1, 1):  # legs (visual only: nothing collides with them)
        for sy in (-1, 1):
            base.append(_vbox((0.04, 0.04, 0.6), (sx * (hx - 0.03), cy + sy * (hy - 0.03), -0.34),
                              dark))
    # slider cabinet walls: back wall, two side walls, low front lip, rails for the lid
    cx, sy0, sw, sd = t.slider_x, t.slider_y, t.slider_width, t.slider_depth
    rim = t.plank_z + t.shelf_rim
    base.append(_box((sw + 0.04, 0.02, rim), (cx, sy0 + sd / 2 + 0.01, rim / 2), wood))
    for s in (-1, 1):
        base.append(_box((0.02, sd, t.lid_z), (cx + s * (sw / 2 + 0.01), sy0, t.lid_z / 2), wood))
    base.append(_box((sw, 0.02, rim), (cx, sy0 - sd / 2 - 0.01, rim / 2), wood))
    # drawer housing under the desk top: side walls, back, floor guides
    dx, dw = t.drawer_x, t.drawer_width
    for s in (-1, 1):
        # (only under the desk top: the notch in front stays clear for the hand)
        depth = 0.26 - t.notch_depth
        base.append(_box((0.015, depth, 0.12), (dx + s * (dw / 2 + 0.012),
                                                t.desk_front + t.notch_depth + depth / 2, -0.10),
                         dark))
    base.append(_box((dw + 0.04, 0.015, 0.12), (dx, t.desk_front + 0.27, -0.10), dark))
    # switch rail and lightbulb pole, LED socket
    base.append(_box((0.12, 0.05, 0.01), (t.switch_x + 0.04, t.switch_y, 0.005), grey))
    base.append(_vbox((0.012, 0.012, 0.12), (t.light_x, t.light_y, 0.06), dark))
    base.append(_box((0.05, 0.05, 0.01), (t.button_x, t.button_y, 0.005), grey))
    links = [_link("base_link", "".join(base), mass=0.0)]
    joints = []

    # plank (slider floor)
    plank = _box((sw, sd - 0.02, 0.02), (0, 0, -0.01), wood)
    links.append(_link("plank_link", plank))
    joints.append(_joint("base__plank", "fixed", "base_link", "plank_link", (cx, sy0, t.plank_z)))
    # sliding lid (covers half the shelf), handle knob on top
    lid_w = sw / 2
    lid = _box((lid_w, sd, 0.012), (0, 0, 0), lay.lid_rgba_str) + _box(
        (0.025, 0.03, 0.045), (0, lay.knob_y - sy0, 0.028), dark)
    links.append(_link("slide_link", lid, mass=0.3))
    joints.append(_joint("base__slide", "prismatic", "base_link", "slide_link",
                         (cx + sw / 4, sy0, t.lid_z), axis="-1 0 0", lo=0.0, hi=t.slider_range))
    # drawer tray: floor, walls, front panel, handle bar on standoffs
    dd = 0.24
    tray = [
        _box((dw, dd, 0.01), (0, dd / 2, -0.125), grey),
        _box((0.01, dd, 0.035), (-dw / 2 + 0.005, dd / 2, -0.1025), grey),
        _box((0.01, dd, 0.035), (dw / 2 - 0.005, dd / 2, -0.1025), grey),
        _box((dw, 0.01, 0.035), (0, dd - 0.005, -0.1025), grey),
        _box((dw + 0.02, 0.015, 0.085), (0, 0.0, -0.0875), wood),
        _box((0.015, 0.07, 0.015), (-0.045, -0.035, -0.07), dark),
        _box((0.015, 0.07, 0.015), (0.045, -0.035, -0.07), dark),
        _box((0.11, 0.015, 0.015), (0, -0.075, -0.07), dark),
    ]
    links.append(_link("drawer_link", "".join(tray), mass=0.5))
    joints.append(_joint("base__drawer", "prismatic", "base_link", "drawer_link",
                         (dx, t.desk_front, 0.0), axis="0 -1 0", lo=0.0, hi=t.drawer_range))
    # button (pressed downwards) and switch knob (slides along +x)
    links.append(_link("button_link", _box((0.035, 0.035, 0.02), (0, 0, 0.01), "0.9 0.9 0.9 1"),
                       mass=0.05))
    joints.append(_joint("base__button", "prismatic", "base_link", "button_link",
                         (t.button_x, t.button_y, 0.01), axis="0 0 -1", lo=0.0, hi=0.012))
    links.append(_link("switch_link", _box((0.03, 0.03, 0.05), (0, 0, 0.025), "0.9 0.9 0.9 1"),
                       mass=0.05))
    joints.append(_joint("base__switch", "prismatic", "base_link", "switch_link",
                         (t.switch_x, t.switch_y, 0.01), axis="1 0 0", lo=0.0, hi=t.switch_range))
    links.append(_link("led_link", _vbox((0.03, 0.03, 0.012), (0, 0, 0), "0.1 0.1 0.1 1"), 0.01))
    joints.append(_joint("base__led", "fixed", "base_link", "led_link",
                         (t.button_x, t.button_y + 0.05, 0.006)))
    links.append(_link("light_link", _vbox((0.05, 0.05, 0.05), (0, 0, 0), "0.1 0.1 0.1 1"), 0.01))
    joints.append(_joint("base__light", "fixed", "base_link", "light_link",
                         (t.light_x, t.light_y, 0.14)))
    text = f'<?xml version="1.0"?><robot name="table">{"".join(links)}{"".join(joints)}</robot>'
    return _write(f"table-{lay.name}", text)


def desk_texture(lay: Layout, size: int = 64) -> str | None:
    """A generated PNG texture for the desk top (scenes differ in texture), or None (plain)."""
    import cv2
    import numpy as np

    if lay.desk_texture == "plain":
        return None
    base = np.array(lay.desk_rgba[:3]) * 255
    yy, xx = np.mgrid[0:size, 0:size]
    if lay.desk_texture == "stripes":
        shade = 0.85 + 0.15 * ((xx // 4) % 2)
    elif lay.desk_texture == "checker":
        shade = 0.85 + 0.15 * (((xx // 8) + (yy // 8)) % 2)
    else:
        rng = np.random.default_rng(sum(map(ord, lay.name)))
        shade = 0.85 + 0.15 * rng.random((size, size))
    img = np.clip(base[None, None, :] * shade[..., None], 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".png", img[..., ::-1])
    digest = hashlib.sha1(buf.tobytes()).hexdigest()[:12]
    path = _cache_dir() / f"desk-{lay.name}-{digest}.png"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}.png")
        tmp.write_bytes(buf.tobytes())
        os.replace(tmp, path)
    return str(path)
