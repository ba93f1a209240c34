"""Typed, frozen parameters loaded once from ``params.yaml`` and its overlays.

``load_params(*paths)`` deep-merges the YAML files left to right, validates the result against
``workflow/schemas/params.schema.yaml`` (unknown keys are errors) and builds the dataclasses
below, so no raw dict travels past this module. It is the only YAML reader of the project.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = ROOT / "workflow" / "schemas" / "params.schema.yaml"


class ParamsError(ValueError):
    """A params file is missing, unreadable, or has an unknown or mistyped key."""


@dataclass(frozen=True, kw_only=True)
class BaseConfig:
    seed: int = 0
    profile: str = "default"


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """The play table's rendering and robot options."""

    image_size: int = 64
    gripper_camera: bool = False
    gripper_image_size: int = 64
    robot_visual: str = "collision"

    def __post_init__(self) -> None:
        if self.robot_visual not in ("mesh", "collision", "box"):
            raise ParamsError(f"sim.robot_visual: {self.robot_visual!r} is not mesh|collision|box")


@dataclass(frozen=True, kw_only=True)
class DataConfig:
    """Play data generation in CALVIN's format."""

    root: str = "data/calvin_sim"
    train_scenes: tuple[str, ...] = ("A", "B", "C")
    val_scenes: tuple[str, ...] = ("D",)
    episodes_per_scene: int = 4
    tasks_per_episode: int = 16
    val_episodes_per_scene: int = 2
    workers: int = 2
    ann_window: int = 64


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """CALVIN-protocol evaluation."""

    ep_len: int = 360
    chain_length: int = 5
    num_sequences: int = 100
    scene: str = "D"
    workers: int = 2
    videos: int = 2
    video_size: int = 128
    sequences_seed: int = 0


@dataclass(frozen=True, kw_only=True)
class SimReportConfig:
    """``mowm sim report``: expert success per task and scene."""

    starts: int = 20
    scenes: tuple[str, ...] = ("A", "B", "C", "D")


@dataclass(frozen=True, kw_only=True)
class ClipsConfig:
    """``mowm preprocess``: clips with aligned temporal sampling (paper section 3.1).

    A clip is a current frame ``k``, ``T`` future frames ``k + i * interval`` (i = 1..T) and the
    action chunk of the same physical time at the control rate: ``rel_actions`` of frames
    ``k .. k + chunk - 1`` with ``chunk`` <= ``T * interval`` (default: equal).
    """

    root: str = "data/clips"
    T: int = 4
    interval: int = 4
    stride: int = 8
    image_size: int = 64
    chunk: int | None = None

    def __post_init__(self) -> None:
        for name in ("T", "interval", "stride", "image_size"):
            if getattr(self, name) < 1:
                raise ParamsError(f"clips.{name}: must be >= 1, got {getattr(self, name)}")
        if self.chunk is not None and not 1 <= self.chunk <= self.T * self.interval:
            raise ParamsError(f"clips.chunk: {self.chunk} must be in 1..T*interval = "
                              f"{self.T * self.interval}")

    @property
    def span(self) -> int:
        """Frames from the current frame to the last future frame (``T * interval``)."""
        return self.T * self.interval

    @property
    def chunk_len(self) -> int:
        """Length of the action chunk (``chunk``, or ``T * interval`` when unset)."""
        return self.span if self.chunk is None else self.chunk


@dataclass(frozen=True, kw_only=True)
class Params:
    base: BaseConfig = field(default_factory=BaseConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    data: DataConfig = field(default_factory=DataConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    sim_report: SimReportConfig = field(default_factory=SimReportConfig)
    clips: ClipsConfig = field(default_factory=ClipsConfig)


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read(path: str | os.PathLike[str]) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ParamsError(f"{p}: params file not found")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise ParamsError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ParamsError(f"{p}: top level must be a mapping")
    return data


def _validate(raw: dict, where: str) -> None:
    import jsonschema

    schema = yaml.safe_load(SCHEMA.read_text())
    errors = sorted(jsonschema.Draft202012Validator(schema).iter_errors(raw),
                    key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        key = ".".join(str(p) for p in e.absolute_path) or "<top>"
        if e.validator == "additionalProperties":
            extra = sorted(set(e.instance) - set(e.schema.get("properties", {})))
            key = ".".join([*map(str, e.absolute_path), *extra[:1]])
            raise ParamsError(f"{where}: unknown key {key!r}")
        raise ParamsError(f"{where}: key {key!r}: {e.message}")


def _build(cls: type, raw: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in raw:
            continue
        v = raw[f.name]
        t = hints[f.name]
        if dataclasses.is_dataclass(t):
            v = _build(t, v, f"{prefix}{f.name}.")
        elif typing.get_origin(t) is tuple:
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)


def load_params(*paths: str | os.PathLike[str]) -> Params:
    """Merge ``paths`` (params.yaml first, then overlays), validate, and build :class:`Params`."""
    if not paths:
        paths = (ROOT / "params.yaml",)
    raw: dict = {}
    for p in paths:
        one = _read(p)
        _validate(one, str(p))
        raw = _merge(raw, one)
    try:
        return _build(Params, raw, "")
    except (TypeError, ValueError) as e:
        raise ParamsError(f"{' + '.join(str(p) for p in paths)}: {e}") from None


def as_dict(params: Params) -> dict:
    """Plain nested dict of the parameters (for MLflow and reports)."""
    return dataclasses.asdict(params)
