"""Rollout videos: the static camera every step, the current instruction written small on top.

Frames go to ``<name>.tmp.mp4`` (mp4v) and the file is renamed to its final name when the chain
is finished, so a video that exists is complete.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from mowm.sim.camera import Camera, static_view

FPS = 30
FONT = cv2.FONT_HERSHEY_SIMPLEX


def wrap_text(text: str, width: int, scale: float, thickness: int = 1) -> list[str]:
    """Split ``text`` into lines that fit ``width`` pixels at font ``scale``."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if line and cv2.getTextSize(trial, FONT, scale, thickness)[0][0] > width:
            lines.append(line)
            line = word
        else:
            line = trial
    if line:
        lines.append(line)
    return lines


def overlay(frame: np.ndarray, text: str) -> np.ndarray:
    """An RGB frame with ``text`` written small in its top-left corner (white on a dark band)."""
    size = frame.shape[1]
    scale = max(0.25, size / 512)
    img = np.ascontiguousarray(frame)
    lines = wrap_text(text, size - 4, scale)
    step = int(cv2.getTextSize("Ag", FONT, scale, 1)[0][1] * 1.6) + 1
    if lines:
        band = img[: step * len(lines) + 3]
        band[:] = (band * 0.45).astype(np.uint8)
    for k, line in enumerate(lines):
        cv2.putText(img, line, (2, step * (k + 1)), FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return img


class ChainVideo:
    """Records one chain from the static camera of an env, at ``size`` x ``size``."""

    def __init__(self, path: str | os.PathLike[str], size: int):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(self.path.stem + ".tmp.mp4")
        self.camera = Camera(*static_view(), size)
        self.writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*"mp4v"), FPS,
                                      (size, size))
        if not self.writer.isOpened():
            raise RuntimeError(f"cv2.VideoWriter cannot write {self.tmp} (mp4v)")
        self.frames = 0

    def capture(self, env, text: str) -> None:
        """Render the env's static camera and append the frame with ``text`` on it."""
        rgb = overlay(self.camera.render(env.pb), text)
        self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it to its final name."""
        self.writer.release()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop a partial recording."""
        self.writer.release()
        self.tmp.unlink(missing_ok=True)
