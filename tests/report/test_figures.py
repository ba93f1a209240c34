"""Figures: PNGs of the success rates and losses; copies of the strips."""

from __future__ import annotations

from pathlib import Path

from mowm.config import Params
from mowm.report.collect import MeasuredRow, Stat
from mowm.report.figures import copy_strips, keyframe_strip, plot_losses, plot_success


def _row(variant: str) -> MeasuredRow:
    return MeasuredRow(variant=variant, label=variant,
                       sr=tuple(Stat(0.9 - 0.1 * i, 0.02) for i in range(5)),
                       avg_len=Stat(3.5), num_sequences=4, seeds=(0, 1),
                       spread_kind="std over seeds", results=Path("r.json"))


def test_plots(tmp_path: Path) -> None:
    fig = plot_success([_row("concat"), _row("none")], tmp_path / "s.png")
    assert fig.name == "s.png" and (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
    assert plot_losses({"concat": []}, tmp_path / "l.png") is None
    assert plot_losses({"concat": [(0, 1.0), (10, 0.5)]}, tmp_path / "l.png") is not None
    assert (tmp_path / "l.png").is_file()


def test_copy_strips(tmp_path: Path, monkeypatch, params: Params) -> None:  # noqa: ANN001
    monkeypatch.chdir(tmp_path)
    viz = tmp_path / "results" / "visualize_pixel_wm" / "default"
    viz.mkdir(parents=True)
    (viz / "clip_00.png").write_bytes(b"png0")
    (viz / "metrics.json").write_text("{}")
    dest = tmp_path / "figs"
    dest.mkdir()
    figs = copy_strips(params, dest)
    assert [f.name for f in figs] == ["pixel_wm_clip_00.png"]
    assert (dest / "pixel_wm_clip_00.png").read_bytes() == b"png0"


def test_keyframe_strip(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    video = tmp_path / "chain_0000.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (32, 24))
    for i in range(20):  # frame i is uniformly grey level 10 * i
        writer.write(np.full((24, 32, 3), 10 * i, dtype=np.uint8))
    writer.release()
    fig = keyframe_strip(video, tmp_path / "k.png", frames=4)
    assert fig is not None and "4 of 20 frames" in fig.caption
    img = cv2.imread(str(tmp_path / "k.png"))
    assert img.shape == (28, 4 * 36, 3)  # 2-px white border around each of 4 tiles
    levels = [int(img[14, 18 + 36 * k, 0]) for k in range(4)]  # tile centres
    assert levels == sorted(levels) and levels[0] < 15 and levels[-1] > 175  # first..last
    (tmp_path / "empty.mp4").write_bytes(b"")
    assert keyframe_strip(tmp_path / "empty.mp4", tmp_path / "e.png") is None
