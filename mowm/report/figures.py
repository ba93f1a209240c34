"""The report's figures (matplotlib, Agg backend) and copies of the world models' PNG strips.

* ``success_by_position.png``: success rate of the ``i``-th task of a chain (sr1..sr5) per
  measured variant, with the paper's MoWM row dashed for reference.
* ``training_loss.png``: ``train/loss`` of every variant's policy run (MLflow metric history).
* ``rollout_keyframes.png``: evenly spaced frames of a recorded rollout (the first video of
  the first seed of the MoWM variant, paper figure 2);
* ``pixel_wm_clip_<k>.png`` / ``latent_decoder_strip.png``: copies of the strips that
  ``visualize_pixel_wm`` and ``train_latent_decoder`` wrote.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.report.collect import MeasuredRow
from mowm.report.paper import PaperRow

SUCCESS_FIGURE = "success_by_position.png"
LOSS_FIGURE = "training_loss.png"
LATENT_STRIP = "latent_decoder_strip.png"
ROLLOUT_FIGURE = "rollout_keyframes.png"
KEYFRAMES = 8


@dataclass(frozen=True)
class Figure:
    """A file under ``figures/`` and its caption."""

    name: str
    caption: str


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_success(rows: Sequence[MeasuredRow], path: Path,
                 reference: PaperRow | None = None) -> Figure:
    """Success rate vs chain position per variant (error bars: std over seeds when known)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for row in rows:
        x = list(range(1, len(row.sr) + 1))
        err = [s.spread or 0.0 for s in row.sr]
        ax.errorbar(x, [s.mean for s in row.sr], yerr=err if any(err) else None,
                    marker="o", capsize=3, label=row.variant)
    if reference is not None:
        ax.plot(range(1, len(reference.sr) + 1), reference.sr, "k--",
                label=f"{reference.method} (paper)")
    ax.set_xlabel("task position in the chain")
    ax.set_ylabel("success rate")
    ax.set_xticks(range(1, 6))
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path.name, "Success rate of the i-th task of a chain, per variant (ours; "
                  "dashed: the paper's MoWM, reported, not measured).")


def plot_losses(histories: Mapping[str, Sequence[tuple[int, float]]],
                path: Path) -> Figure | None:
    """Training loss vs step of every variant with a history; None when there is none."""
    curves = {v: h for v, h in histories.items() if h}
    if not curves:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for variant, hist in curves.items():
        ax.plot([s for s, _ in hist], [v for _, v in hist], label=variant)
    ax.set_xlabel("step")
    ax.set_ylabel("train/loss (diffusion, eq. 7)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path.name, "Training loss of each variant's policy (MLflow metric history).")


def strip_sources(params: Params) -> list[tuple[Path, str, str]]:
    """``(source, name under figures/, caption)`` of every strip that exists."""
    from mowm.paths import model_dir, pixel_viz_dir

    found = []
    for src in sorted(pixel_viz_dir(params).glob("clip_*.png")):
        found.append((src, f"pixel_wm_{src.name}",
                      f"Pixel world model G (eq. 1), {src.stem}: copied from {src}."))
    latent = model_dir(params.latent_decoder, params) / "strip.png"
    if latent.is_file():
        found.append((latent, LATENT_STRIP,
                      f"Latent world model, decoded tokens (paper 4.3): copied from {latent}."))
    return found


def keyframe_strip(video: Path, path: Path, frames: int = KEYFRAMES) -> Figure | None:
    """``frames`` evenly spaced frames of the mp4 ``video`` side by side (None when it has no
    readable frame)."""
    import cv2
    import numpy as np

    cap = cv2.VideoCapture(str(video))
    all_frames = []
    ok, img = cap.read()
    while ok:
        all_frames.append(img)
        ok, img = cap.read()
    cap.release()
    if not all_frames:
        return None
    pick = np.unique(np.linspace(0, len(all_frames) - 1, frames).round().astype(int))
    tiles = [np.pad(all_frames[i], ((2, 2), (2, 2), (0, 0)), constant_values=255) for i in pick]
    cv2.imwrite(str(path), np.concatenate(tiles, axis=1))
    return Figure(path.name, f"Keyframes of a rollout ({len(pick)} of {len(all_frames)} "
                             f"frames, paper figure 2): {video}.")


def copy_strips(params: Params, dest: Path) -> list[Figure]:
    """Copy the strips into ``dest``; the figures made."""
    out = []
    for src, name, caption in strip_sources(params):
        shutil.copyfile(src, dest / name)
        out.append(Figure(name, caption))
    return out


__all__ = ["LATENT_STRIP", "LOSS_FIGURE", "ROLLOUT_FIGURE", "SUCCESS_FIGURE", "Figure",
           "copy_strips", "keyframe_strip", "plot_losses", "plot_success", "strip_sources"]
