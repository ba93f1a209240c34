"""Tests of the generated URDF assets: they load, and the three Panda visuals agree."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pybullet
import pytest
from pybullet_utils import bullet_client

from mowm.sim import assets
from mowm.sim.scenes import SCENES

TABLE_LINKS = {"base_link", "plank_link", "slide_link", "drawer_link", "button_link",
               "switch_link", "led_link", "light_link"}
TABLE_JOINTS = {"base__slide", "base__drawer", "base__button", "base__switch"}


@pytest.fixture
def pb() -> Iterator[bullet_client.BulletClient]:
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


def _links(pb: bullet_client.BulletClient, uid: int) -> dict[str, int]:
    out = {pb.getBodyInfo(uid)[0].decode(): -1}
    for j in range(pb.getNumJoints(uid)):
        out[pb.getJointInfo(uid, j)[12].decode()] = j
    return out


def _joint_names(pb: bullet_client.BulletClient, uid: int) -> dict[str, int]:
    return {pb.getJointInfo(uid, j)[1].decode(): pb.getJointInfo(uid, j)[2]
            for j in range(pb.getNumJoints(uid))}


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_table_urdf_loads_with_calvin_names(pb: bullet_client.BulletClient, scene: str) -> None:
    path = assets.table_urdf(SCENES[scene])
    assert Path(path).is_file() and assets.table_urdf(SCENES[scene]) == path  # cached
    uid = pb.loadURDF(path, useFixedBase=True)
    assert uid >= 0
    assert set(_links(pb, uid)) == TABLE_LINKS
    joints = _joint_names(pb, uid)
    assert TABLE_JOINTS <= set(joints)
    for name in TABLE_JOINTS:
        assert joints[name] == pybullet.JOINT_PRISMATIC, name


def test_scene_tables_differ() -> None:
    paths = {assets.table_urdf(lay) for lay in SCENES.values()}
    assert len(paths) == len(SCENES)


def test_blocks_load(pb: bullet_client.BulletClient) -> None:
    for spec in assets.BLOCKS:
        uid = pb.loadURDF(assets.block_urdf(spec), (0, 0, 1))
        lo, hi = pb.getAABB(uid, -1)
        size = [h - lo_ for lo_, h in zip(lo, hi, strict=True)]
        assert size == pytest.approx(list(spec.size), abs=3e-3)  # AABB margin
        assert pb.getDynamicsInfo(uid, -1)[0] == pytest.approx(spec.mass)
        rgba = pb.getVisualShapeData(uid)[0][7]
        assert rgba == pytest.approx(spec.rgba)


def test_panda_visuals_load_with_same_links(pb: bullet_client.BulletClient) -> None:
    counts, names, geoms = {}, {}, {}
    for visual in assets.PANDA_VISUALS:
        path = assets.panda_urdf(visual)
        uid = pb.loadURDF(path, useFixedBase=True)
        assert uid >= 0, visual
        counts[visual] = pb.getNumJoints(uid)
        names[visual] = list(_links(pb, uid))
        geoms[visual] = {v[2] for v in pb.getVisualShapeData(uid)}
    assert counts["mesh"] == counts["collision"] == counts["box"] > 10
    assert names["mesh"] == names["collision"] == names["box"]
    assert geoms["box"] == {pybullet.GEOM_BOX}
    assert pybullet.GEOM_MESH in geoms["mesh"] and pybullet.GEOM_MESH in geoms["collision"]
    assert len({assets.panda_urdf(v) for v in assets.PANDA_VISUALS}) == 3


def test_panda_visual_files() -> None:
    mesh = Path(assets.panda_urdf("mesh")).read_text()
    coll = Path(assets.panda_urdf("collision")).read_text()
    box = Path(assets.panda_urdf("box")).read_text()
    assert "package://" not in mesh and "/meshes/visual/" in mesh
    # the collision variant draws the collision meshes: no visual mesh is referenced any more
    assert "/meshes/visual/" not in coll and "/meshes/collision/" in coll
    assert "<box size=" in box and "/meshes/visual/" not in box


def test_panda_unknown_visual() -> None:
    with pytest.raises(ValueError, match="robot_visual"):
        assets.panda_urdf("fancy")


def test_desk_textures() -> None:
    plain = [n for n, lay in SCENES.items() if lay.desk_texture == "plain"]
    for name, lay in SCENES.items():
        tex = assets.desk_texture(lay)
        if name in plain:
            assert tex is None
        else:
            assert tex is not None and Path(tex).is_file() and tex.endswith(".png")
