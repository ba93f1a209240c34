"""The dual-arm table's robot asset: pybullet_data's xArm6 with its gripper (6 joints and a
parallel gripper per arm, the AgileX Piper's joint count), its visual meshes swappable for
boxes as the play table's Panda (:func:`mowm.sim.assets.panda_urdf`): the meshes cost 32.6 ms a
64 px TinyRenderer frame for two arms, the boxes 1.1 ms (idle machine;
``python experiments/agilex_probes.py render``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pybullet_data

from mowm.sim.assets import _obj_bounds, _write

ARM_VISUALS = ("mesh", "box")


def _stl_bounds(path: Path) -> tuple[list[float], list[float]]:
    """Bounds of a binary STL (80-byte header, count, 50-byte triangles) or an ASCII one."""
    data = path.read_bytes()
    if data[:5] == b"solid" and b"facet" in data[:400]:
        xyz = np.array([[float(v) for v in ln.split()[1:4]] for ln in data.decode().splitlines()
                        if ln.strip().startswith("vertex")])
    else:
        n = int(np.frombuffer(data, np.uint32, 1, 80)[0])
        rec = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                            ("a", "<u2")]), n, 84)
        xyz = rec["v"].reshape(-1, 3)
    return xyz.min(0).tolist(), xyz.max(0).tolist()


def _bounds(path: Path) -> tuple[list[float], list[float]]:
    return _obj_bounds(path) if path.suffix.lower() == ".obj" else _stl_bounds(path)


def xarm_urdf(visual: str = "box") -> str:
    """The xArm6-with-gripper URDF, package paths resolved; ``box``: one box per visual mesh
    (the mesh's bounding box in the visual's frame), ``mesh``: the original meshes."""
    if visual not in ARM_VISUALS:
        raise ValueError(f"agilex.robot_visual: {visual!r} is not one of {ARM_VISUALS}")
    root = Path(pybullet_data.getDataPath()) / "xarm"
    text = (root / "xarm6_with_gripper.urdf").read_text()
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    text = text.replace("package://", f"{root}/")
    if visual == "mesh":
        return _write("xarm-mesh", text)

    def swap(match: re.Match[str]) -> str:
        block = match.group(0)
        mesh = re.search(r'<mesh filename="([^"]+)"[^>]*/>', block)
        if mesh is None:
            return block
        lo, hi = _bounds(Path(mesh.group(1)))
        size = " ".join(f"{h - lo_:.4f}" for lo_, h in zip(lo, hi, strict=True))
        centre = np.add(lo, hi) / 2
        org = re.search(r'<origin rpy="([^"]+)" xyz="([^"]+)"/>', block)
        rpy, xyz = (org.group(1), org.group(2)) if org else ("0 0 0", "0 0 0")
        import pybullet as pb

        rot = np.array(pb.getMatrixFromQuaternion(pb.getQuaternionFromEuler(
            [float(v) for v in rpy.split()]))).reshape(3, 3)
        at = np.array([float(v) for v in xyz.split()]) + rot @ centre
        block = re.sub(r"<origin[^>]*/>", "", block)
        block = block.replace(mesh.group(0), f'<box size="{size}"/>')
        return block.replace("<visual>", f'<visual>\n<origin rpy="{rpy}" xyz="'
                             + " ".join(f"{v:.5f}" for v in at) + '"/>', 1)

    text = re.sub(r"<visual>.*?</visual>", swap, text, flags=re.S)
    return _write("xarm-box", text)


__all__ = ["ARM_VISUALS", "xarm_urdf"]
