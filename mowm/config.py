"""Typed, frozen parameters loaded once from ``params.yaml`` and its overlays.

``load_params(*paths)`` deep-merges the YAML files left to right (an empty mapping in a later
file clears the key: ``policy: {perception: {}}`` turns the default front-end off), validates
the result against ``workflow/schemas/params.schema.yaml`` (unknown keys are errors) and builds
the dataclasses of :mod:`mowm.config_sections` and :mod:`mowm.config_training` (re-exported
here), so no raw dict travels past this module. It is the only YAML reader of the project.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mowm.config_sections import (  # noqa: F401 (re-exported)
    AgilexConfig,
    BaseConfig,
    ClipsConfig,
    DataConfig,
    EncoderConfig,
    EvalConfig,
    EvalTasksConfig,
    FeaturesConfig,
    ParamsError,
    RolloutConfig,
    SimConfig,
    SimReportConfig,
    TextConfig,
    TokensConfig,
    TrackingConfig,
)
from mowm.config_training import (  # noqa: F401 (re-exported)
    LatentDecoderConfig,
    LatentWMConfig,
    PixelWMConfig,
    PolicyConfig,
    PretrainEncoderConfig,
    TrainSection,
)

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = ROOT / "workflow" / "schemas" / "params.schema.yaml"


@dataclass(frozen=True, kw_only=True)
class Params:
    base: BaseConfig = field(default_factory=BaseConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    data: DataConfig = field(default_factory=DataConfig)
    agilex: AgilexConfig = field(default_factory=AgilexConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    sim_report: SimReportConfig = field(default_factory=SimReportConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    eval_tasks: EvalTasksConfig = field(default_factory=EvalTasksConfig)
    clips: ClipsConfig = field(default_factory=ClipsConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    text: TextConfig = field(default_factory=TextConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    pretrain_encoder: PretrainEncoderConfig = field(default_factory=PretrainEncoderConfig)
    tokens: TokensConfig = field(default_factory=TokensConfig)
    latent_wm: LatentWMConfig = field(default_factory=LatentWMConfig)
    latent_decoder: LatentDecoderConfig = field(default_factory=LatentDecoderConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    pixel_wm: PixelWMConfig = field(default_factory=PixelWMConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)


def _merge(a: dict, b: dict) -> dict:
    """``b`` over ``a``, mappings merged key by key; an empty mapping in ``b`` replaces."""
    out = dict(a)
    for k, v in b.items():
        nested = isinstance(v, dict) and v and isinstance(out.get(k), dict)
        out[k] = _merge(out[k], v) if nested else v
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


def _int_types(t: Any) -> tuple[bool, bool]:
    """Whether the type ``t`` is an int (``int``, ``int | None``) and whether it is a tuple of
    ints (``tuple[int, ...]``, optionally ``| None``)."""
    args = typing.get_args(t) if typing.get_origin(t) in (typing.Union, types.UnionType) else (t,)
    scalar = int in args
    seq = any(typing.get_origin(a) is tuple and set(typing.get_args(a)) <= {int, Ellipsis}
              for a in args)
    return scalar, seq


def _check_integral(key: str, v: Any, t: Any) -> None:
    """JSON Schema counts 4.0 as an integer; a dataclass int field does not take it."""
    scalar, seq = _int_types(t)
    bad = (scalar and isinstance(v, float)) or (
        seq and isinstance(v, list | tuple) and any(isinstance(x, float) for x in v))
    if bad:
        raise ParamsError(f"key {key!r}: {v!r} must be an integer (write it without a decimal "
                          "point)")


def _build(cls: type, raw: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in raw:
            continue
        v = raw[f.name]
        t = hints[f.name]
        _check_integral(f"{prefix}{f.name}", v, t)
        if dataclasses.is_dataclass(t):
            v = _build(t, v, f"{prefix}{f.name}.")
        elif typing.get_origin(t) is tuple or (
                v is not None and any(typing.get_origin(a) is tuple for a in typing.get_args(t))):
            v = tuple(v)  # tuple[...] and tuple[...] | None
        kwargs[f.name] = v
    return cls(**kwargs)


def build_settings(cls: type, raw: dict, prefix: str) -> Any:
    """The frozen dataclass ``cls`` from the params mapping ``raw`` (keys under ``prefix``,
    e.g. ``policy.fusion.none.``): an unknown key, a float for an int or the class's own check
    fails as one :class:`ParamsError` naming the key."""
    if not isinstance(raw, dict):
        raise ParamsError(f"{prefix.rstrip('.')}: {raw!r} is not a mapping")
    names = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(raw) - set(names))
    if unknown:
        raise ParamsError(f"key {prefix}{unknown[0]!s}: unknown (known: {', '.join(names)})")
    try:
        return _build(cls, raw, prefix)
    except ParamsError:
        raise
    except (TypeError, ValueError) as e:
        raise ParamsError(f"{prefix.rstrip('.')}: {e}") from None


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
