"""Fusion of the two world models' features (paper section 3.2, eq. 4-6) and its registry.

Every variant is a :class:`Fusion` (an ``nn.Module``) in its own file of this package,
registered in :data:`FUSIONS` under its file name; the package imports every module in it, so
a new variant is one new file with ``@FUSIONS.register("<file name>")`` on its class, and
enabling it is a ``policy.variants`` edit in params. Settings of its own are a frozen dataclass
``Settings`` on its class (the fields and their defaults); params set them under
``policy.fusion.<name>`` and the variant reads them as ``self.settings`` (``none``'s
``frame_channels`` is one).

The interface is uniform: the constructor takes
``(cfg: PolicyConfig, *, c_low, c_latent, d_text, n_tokens, image_size)`` (a variant builds its
layers in :meth:`Fusion.build`; the base class builds eq. 4's projections ``w_pixel`` and
``w_latent`` for the variants whose ``needs_pixel`` / ``needs_latent`` are set) and ``forward``
takes keyword arguments only,

* ``phi_pixel`` [B, T, N_s, C_low]: Phi_pixel of eq. 3 (the pixel world model's features);
* ``phi_latent`` [B, T, N_s, C_latent]: Phi_latent (the latent world model's predictions);
* ``text_pooled`` [B, D_text]: the instruction's pooled embedding;
* ``frame`` [B, 3, H, W]: the current frame in [0, 1] (H = W = ``image_size``);
* ``scene_obs`` [B, 24]: the simulator's privileged scene state (CALVIN's layout), read only by
  the ``state`` diagnostic;
* ``robot_obs`` [B, 15]: the raw robot state (the head reads it in every variant; a fusion
  reads it only for ``state`` with ``policy.fusion.state.scene_relative``);
* ``fixtures`` [B, 6, 3]: where the scene's fixtures are (mowm.sim.scenes.fixture_positions),
  read only by ``state`` with ``policy.fusion.state.scene_layout``;

and returns Phi_final [B, T', N_s, D] (D = ``cfg.dim``): T' = T for the variants that read a
world model, T' = 1 for ``none`` (the current frame is one time step); ``out_tokens`` is its N_s
(``n_tokens`` unless a variant sets its own, as ``state`` with ``policy.fusion.state.scene_tokens:
objects``). The class attributes
``needs_pixel``, ``needs_latent``, ``needs_text``, ``needs_frame``, ``needs_scene``,
``needs_robot`` and ``needs_fixtures`` (set per instance where an option changes them) say
which inputs a variant reads; the others may be ``None``, so a planner or feature cache can
skip the world models a variant does not use. Inputs are never modified in place, and the world
models' parameters are not part of a fusion module (features come in as tensors).

| name | Phi_final | paper (Table 2) |
|---|---|---|
| ``concat`` | W_gate Linear(Concat(Phi'_latent, Phi'_pixel)) + Phi'_pixel (eq. 4-6) | row 1 |
| ``cross_attn`` | Phi'_pixel + CrossAttn(Phi'_pixel -> Phi'_latent), then an FFN | row 2 |
| ``pixel_only`` | Phi'_pixel (eq. 4; VPP-like) | row 3 |
| ``latent_only`` | Phi'_latent (eq. 4) | ours |
| ``none`` | tokens of a small CNN on the current frame (Diffusion Policy) | ours |
| ``adaptive`` | per-token mix of Phi'_latent, Phi'_pixel gated by text + features | sec. 5 |
| ``state`` | tokens of an MLP on the privileged ``scene_obs`` (no images): a diagnostic | ours |
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import torch
from torch import nn

from mowm.config import PolicyConfig, build_settings
from mowm.config_sections import ParamsError
from mowm.registry import Registry, import_plugins, package_modules

INPUTS = ("phi_pixel", "phi_latent", "text_pooled", "frame", "scene_obs", "robot_obs",
          "fixtures")
SCENE_OBS_DIM = 24  # CALVIN's scene_obs
ROBOT_OBS_DIM = 15  # CALVIN's robot_obs


class Fusion(nn.Module):
    """Base class of the fusion variants: builds Phi_final [B, T', N_s, D] from the inputs
    its ``needs_*`` attributes name (see the module docstring for the shapes)."""

    name: ClassVar[str] = ""
    # the variant's own settings: a frozen dataclass whose fields and defaults are the keys of
    # policy.fusion.<name> (built into ``self.settings``); None: the variant has none
    Settings: ClassVar[type | None] = None
    needs_pixel: bool = False
    needs_latent: bool = False
    needs_text: bool = False
    needs_frame: bool = False
    needs_scene: bool = False
    needs_robot: bool = False
    needs_fixtures: bool = False

    def __init__(self, cfg: PolicyConfig, *, c_low: int, c_latent: int, d_text: int,
                 n_tokens: int, image_size: int) -> None:
        super().__init__()
        self.cfg, self.dim = cfg, cfg.dim
        self.c_low, self.c_latent, self.d_text = c_low, c_latent, d_text
        self.n_tokens, self.image_size = n_tokens, image_size
        self.out_tokens = n_tokens  # tokens per step of Phi_final (a variant may set its own)
        self.settings = variant_settings(type(self), cfg)
        # eq. 4: Phi' = W Phi (after a LayerNorm) for each world model's features it reads
        if type(self).needs_pixel:
            self.w_pixel = projection(c_low, cfg.dim)
        if type(self).needs_latent:
            self.w_latent = projection(c_latent, cfg.dim)
        self.build()

    def build(self) -> None:
        """The variant's own layers, built after eq. 4's ``w_pixel`` / ``w_latent`` (from
        ``self.cfg``, ``self.dim``, ``self.c_low``, ``self.c_latent``, ``self.d_text``,
        ``self.n_tokens``, ``self.image_size``); a variant sets ``needs_*`` flags that its
        options change here too."""

    def needs(self) -> tuple[str, ...]:
        """The ``forward`` inputs this variant reads (a subset of :data:`INPUTS`; a variant
        whose options change them sets the ``needs_*`` flags on the instance)."""
        flags = (self.needs_pixel, self.needs_latent, self.needs_text, self.needs_frame,
                 self.needs_scene, self.needs_robot, self.needs_fixtures)
        return tuple(k for k, f in zip(INPUTS, flags, strict=True) if f)

    def forward(self, *, phi_pixel: torch.Tensor | None = None,
                phi_latent: torch.Tensor | None = None,
                text_pooled: torch.Tensor | None = None,
                frame: torch.Tensor | None = None,
                scene_obs: torch.Tensor | None = None,
                robot_obs: torch.Tensor | None = None,
                fixtures: torch.Tensor | None = None) -> torch.Tensor:
        given = {"phi_pixel": phi_pixel, "phi_latent": phi_latent, "text_pooled": text_pooled,
                 "frame": frame, "scene_obs": scene_obs, "robot_obs": robot_obs,
                 "fixtures": fixtures}
        self._check(given)
        return self.fuse(**{k: given[k] for k in self.needs()})

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        """Phi_final from the inputs named by :meth:`needs` (checked by ``forward``)."""
        raise NotImplementedError

    def fit_statistics(self, scene_obs: torch.Tensor | None,
                       robot_obs: torch.Tensor | None = None,
                       fixtures: torch.Tensor | None = None) -> None:
        """Normaliser statistics of the variant's own inputs from the training clips
        (``scene_obs`` [N, 24], ``robot_obs`` [N, 15] and ``fixtures`` [N, 6, 3] of their
        current frames); most variants have none."""

    def _check(self, given: dict[str, torch.Tensor | None]) -> None:
        want = {"phi_pixel": (4, self.c_low), "phi_latent": (4, self.c_latent),
                "text_pooled": (2, self.d_text), "frame": (4, 3),
                "scene_obs": (2, SCENE_OBS_DIM), "robot_obs": (2, ROBOT_OBS_DIM),
                "fixtures": (3, 3)}
        batch: int | None = None
        steps: int | None = None
        for k in self.needs():
            x = given[k]
            if x is None:
                raise ValueError(f"fusion {self.name!r} needs {k}, got None")
            ndim, ch = want[k]
            if x.ndim != ndim or x.shape[1 if k == "frame" else -1] != ch:
                raise ValueError(f"fusion {self.name!r}: {k} has shape {tuple(x.shape)}, "
                                 f"expected {ndim} dims with {ch} channels")
            if k.startswith("phi_"):
                if x.shape[2] != self.n_tokens:
                    raise ValueError(f"fusion {self.name!r}: {k} has {x.shape[2]} tokens per "
                                     f"step, expected N_s = {self.n_tokens}")
                steps = _agreed(steps, x.shape[1], f"fusion {self.name!r}: phi_pixel and "
                                f"phi_latent have different T ({steps} and {x.shape[1]})")
            if k == "frame" and tuple(x.shape[-2:]) != (self.image_size, self.image_size):
                raise ValueError(f"fusion {self.name!r}: frame is {tuple(x.shape[-2:])}, "
                                 f"expected {self.image_size} x {self.image_size}")
            batch = _agreed(batch, x.shape[0],
                            f"fusion {self.name!r}: {k} has batch {x.shape[0]}, not {batch}")


def _agreed(seen: int | None, size: int, error: str) -> int:
    """``size``, which must equal the ``seen`` size of the inputs checked before it (None: no
    input yet); else ``ValueError(error)``."""
    if seen not in (None, size):
        raise ValueError(error)
    return size


def projection(c_in: int, dim: int) -> nn.Sequential:
    """eq. 4's W (``c_in`` -> D) after a LayerNorm on the raw features: the two world models'
    features come in at unrelated scales, the LayerNorm keeps that out of the optimiser's way."""
    return nn.Sequential(nn.LayerNorm(c_in), nn.Linear(c_in, dim))


def token_grid(n_tokens: int) -> int:
    """The side ``h = w`` of the square token grid of ``n_tokens`` (N_s) tokens."""
    g = math.isqrt(n_tokens)
    if g * g != n_tokens:
        raise ValueError(f"N_s = {n_tokens} tokens is not a square grid")
    return g


FUSIONS: Registry[type[Fusion]] = Registry("fusion")
"""Fusion variants by name (= file name in this package)."""


def build_fusion(name: str, cfg: PolicyConfig, *, c_low: int, c_latent: int, d_text: int,
                 n_tokens: int, image_size: int) -> Fusion:
    """The fusion variant ``name`` (a :data:`FUSIONS` key) for these feature sizes."""
    return FUSIONS.get(name)(cfg, c_low=c_low, c_latent=c_latent, d_text=d_text,
                             n_tokens=n_tokens, image_size=image_size)


def variant_settings(cls: type[Fusion], cfg: PolicyConfig) -> Any:
    """``cls.Settings`` from ``policy.fusion.<cls.name>`` (the dataclass defaults where a key is
    not given); None for a variant without settings (which then must have none given)."""
    raw = cfg.fusion.get(cls.name) or {}
    if cls.Settings is None:
        if raw:
            raise ParamsError(f"policy.fusion.{cls.name}: the variant {cls.name!r} has no "
                              f"settings (got {sorted(raw)})")
        return None
    return build_settings(cls.Settings, raw, f"policy.fusion.{cls.name}.")


def check_variants(names: tuple[str, ...] | list[str],
                   cfg: PolicyConfig | None = None) -> None:
    """Raise ``KeyError`` naming the first unknown variant (e.g. of ``policy.variants``), and
    with ``cfg`` a :class:`ParamsError` for a ``policy.fusion`` entry that names no variant or
    holds a key or value its variant refuses."""
    for n in names:
        FUSIONS.get(n)
    for n in (cfg.fusion if cfg is not None else {}):
        if n not in FUSIONS.names():
            raise ParamsError(f"policy.fusion.{n}: no such fusion variant (known: "
                              f"{', '.join(FUSIONS.names())})")
        variant_settings(FUSIONS.get(n), cfg)


def _register_all() -> None:
    import_plugins(package_modules(__name__, __path__), "fusion")
    for n in FUSIONS.names():
        FUSIONS.get(n).name = n


_register_all()

__all__ = ["FUSIONS", "INPUTS", "ROBOT_OBS_DIM", "SCENE_OBS_DIM", "Fusion", "build_fusion",
           "check_variants", "projection", "token_grid", "variant_settings"]
