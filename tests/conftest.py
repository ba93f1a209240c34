"""Fixtures shared across test packages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mowm.config import load_params

ROOT = Path(__file__).resolve().parent.parent


def write_moving_square(split_dir: Path, *, episodes: int = 2, length: int = 60,
                        size: int = 32, seed: int = 0, gripper: bool = False) -> None:
    """A CALVIN-format split where a coloured square moves at a constant, per-window velocity
    (real motion for the world models to learn), robot_obs[0:2] = its position; with
    ``gripper`` an ``rgb_gripper`` image too (the static one's colours inverted)."""
    from mowm.data.calvin import CalvinWriter

    rng = np.random.default_rng(seed)
    ep_ids, windows, anns, tasks = [], [], [], []
    names = (("push the square right", "push_right"), ("push the square down", "push_down"))
    with CalvinWriter(split_dir) as w:
        frame = 0
        for ep in range(episodes):
            a = frame
            pos = rng.uniform(4, size - 12, size=2)
            vel = np.array([0.25, 0.0]) if ep % 2 == 0 else np.array([0.0, 0.25])
            for _ in range(length):
                img = np.full((size, size, 3), 40, np.uint8)
                x, y = (pos % (size - 8)).astype(int)
                img[y:y + 8, x:x + 8] = (220, 60, 30)
                obs = np.zeros(15)
                obs[:2] = pos
                rel = np.zeros(7)
                rel[:2] = vel
                scene = np.zeros(24)
                scene[:2] = pos
                cams = {"rgb_gripper": 255 - img} if gripper else {}
                w.write_frame(frame, rgb_static=img, actions=rel.copy(), rel_actions=rel,
                              robot_obs=obs, scene_obs=scene, **cams)
                pos = pos + vel
                frame += 1
            ep_ids.append((a, frame - 1))
            windows.append((a, frame - 1))
            anns.append(names[ep % 2][0])
            tasks.append(names[ep % 2][1])
        lang = {"info": {"episodes": [], "indx": windows},
                "language": {"ann": anns, "task": tasks,
                             "emb": np.zeros((len(anns), 1, 8), np.float32)}}
        w.commit(np.array(ep_ids), {"calvin_scene_A": [0, frame - 1]}, lang)


@pytest.fixture(scope="session")
def tiny_clips(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Clips of a two-split moving-square dataset for profile ``smoke`` (32 px, T = 2): returns
    the clips root (``<root>/smoke/{training,validation}``)."""
    from mowm.data.clips import preprocess

    base = tmp_path_factory.mktemp("tiny_clips")
    for i, split in enumerate(("training", "validation")):
        write_moving_square(base / "calvin" / split, seed=i)
    overlay = base / "overlay.yaml"
    overlay.write_text(f"base: {{profile: smoke}}\nclips: {{root: {base / 'clips'}}}\n")
    params = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml",
                         overlay)
    preprocess(params, source=str(base / "calvin"), progress=False)
    return base / "clips"
