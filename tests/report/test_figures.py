"""Figures: PNGs of the success rates and losses; copies of the strips."""

from __future__ import annotations

from pathlib import Path

from mowm.config import Params
from mowm.report.collect import MeasuredRow, Stat
from mowm.report.figures import copy_strips, plot_losses, plot_success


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
