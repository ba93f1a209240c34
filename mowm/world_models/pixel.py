"""The pixel-space world model G of paper section 3.1 (eq. 1) and its single-pass features (eq. 3).

G is Stable Video Diffusion's UNet (diffusers' ``UNetSpatioTemporalConditionModel``) as VPP
uses it: its input is the noisy latents of the T future frames concatenated, channel-wise and
per frame, with the latent of the conditioning frame x_0 (SVD's 8-channel layout: ``[z_t,
z_0]``); ``encoder_hidden_states`` are the instruction's text tokens projected to
``cross_attention_dim`` (they replace SVD's CLIP image embedding); ``added_time_ids`` are SVD's
``(fps - 1, motion_bucket_id, noise_aug_strength)``.

Latent spaces (:class:`LatentCodec`):

* ``vae`` (paper profile): SVD img2vid's ``AutoencoderKLTemporalDecoder`` (frozen), UNet and VAE
  loaded from the local directory ``pixel_wm.pretrained`` and the UNet fine-tuned;
* ``s2d`` (default): a lossless space-to-depth "latent" of ``f x f`` pixel patches
  ([3, H, W] -> [3 f^2, H/f, W/f]), nothing to train;
* ``pixel``: the frames resized to ``H/f`` (area), bilinear back up to decode.

Diffusion (eq. 1) is SVD's: EDM preconditioning of a v-predicting network with sigma_data = 1,
exactly what diffusers' ``EulerDiscreteScheduler(prediction_type="v_prediction")`` inverts
(:func:`edm_scalings`), log-normal training sigmas, the conditioning frame noise-augmented.

On disk (:func:`save_pixel_wm` / :func:`load_pixel_wm`): ``model_config.json`` (the params
section, the UNet's and VAE's diffusers configs, shapes) and ``model.safetensors``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from mowm.config import PixelWMConfig
from mowm.saved_model import CONFIG_FILE, MODEL_FILE, SavedModel
from mowm.world_models.pixel_data import LatentCodec, Resize, SpaceToDepth, SVDVae

FORMAT = "mowm-pixel-wm/1"
#: SVD img2vid's scheduler (``scheduler/scheduler_config.json``), what :meth:`sample` uses
SVD_SCHEDULER = {"num_train_timesteps": 1000, "beta_start": 0.00085, "beta_end": 0.012,
                 "beta_schedule": "scaled_linear", "prediction_type": "v_prediction",
                 "interpolation_type": "linear", "use_karras_sigmas": True,
                 "timestep_spacing": "leading", "timestep_type": "continuous", "steps_offset": 1}


# ------------------------------------------------------------------------------ eq. 1
def edm_scalings(sigma: torch.Tensor) -> dict[str, torch.Tensor]:
    """SVD's preconditioning of noise level ``sigma`` (eq. 1; sigma_data = 1):
    ``c_in = 1/sqrt(s^2+1)``, ``c_skip = 1/(s^2+1)``, ``c_out = -s/sqrt(s^2+1)``,
    ``c_noise = log(s)/4`` (the UNet's timestep) and the loss weight ``(s^2+1)/s^2``.
    The denoised estimate is ``c_skip * z_noisy + c_out * F(c_in * z_noisy, c_noise)``."""
    s2 = sigma.double() ** 2
    out = {"c_in": 1 / (s2 + 1).sqrt(), "c_skip": 1 / (s2 + 1), "c_out": -sigma / (s2 + 1).sqrt(),
           "c_noise": 0.25 * sigma.double().log(), "weight": (s2 + 1) / s2}
    return {k: v.to(sigma.dtype) for k, v in out.items()}


def v_target(z0: torch.Tensor, eps: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """The v the network should output for ``z0 + sigma * eps``: ``(eps - s z0)/sqrt(1+s^2)``."""
    return (eps - sigma * z0) / (1 + sigma**2).sqrt()


def _bcast(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return x.reshape(-1, *([1] * (like.ndim - 1)))


def _randn(shape: tuple[int, ...], generator: torch.Generator | None, like: torch.Tensor,
           shared: bool) -> torch.Tensor:
    """Gaussian noise of ``shape`` (device and dtype of ``like``); ``shared``: one item's
    draw, expanded over the batch."""
    one = (1, *shape[1:]) if shared else shape
    noise = torch.randn(one, generator=generator, device=like.device, dtype=like.dtype)
    return noise.expand(shape) if shared else noise


def bilinear_to_grid(v: torch.Tensor, grid: int) -> torch.Tensor:
    """U_{h,w} of eq. 3: [N, C, h_i, w_i] -> [N, grid*grid, C] by bilinear interpolation
    (``align_corners=False``, no antialiasing), tokens in row-major order."""
    u = F.interpolate(v.float(), size=(grid, grid), mode="bilinear", align_corners=False)
    return u.flatten(2).transpose(1, 2)


def _check_pretrained(path: str) -> Path:
    p = Path(path)
    missing = [s for s in ("unet", "vae") if not (p / s / "config.json").is_file()]
    if missing:
        raise FileNotFoundError(f"pixel_wm.pretrained: {p} is not a local SVD img2vid directory "
                                f"(no {', '.join(f'{m}/config.json' for m in missing)})")
    return p


def build_unet(cfg: PixelWMConfig, channels: int, T: int, sample_size: int) -> nn.Module:
    """The small SVD-architecture UNet of ``cfg``: cross-attention (spatial and temporal
    transformers) only at the levels ``cfg.attention`` marks, text width ``cross_attention_dim``."""
    from diffusers import UNetSpatioTemporalConditionModel

    n = len(cfg.block_out_channels)
    down = tuple("CrossAttnDownBlockSpatioTemporal" if a else "DownBlockSpatioTemporal"
                 for a in cfg.attention)
    up = tuple("CrossAttnUpBlockSpatioTemporal" if cfg.attention[i] else "UpBlockSpatioTemporal"
               for i in reversed(range(n)))
    return UNetSpatioTemporalConditionModel(
        sample_size=sample_size, in_channels=2 * channels, out_channels=channels,
        down_block_types=down, up_block_types=up, block_out_channels=cfg.block_out_channels,
        addition_time_embed_dim=cfg.addition_time_embed_dim,
        projection_class_embeddings_input_dim=3 * cfg.addition_time_embed_dim,
        layers_per_block=cfg.layers_per_block, cross_attention_dim=cfg.cross_attention_dim,
        num_attention_heads=cfg.num_attention_heads, num_frames=T)


# ------------------------------------------------------------------------------ model
class PixelWorldModel(SavedModel):
    """G: the SVD UNet on ``[z_t, z_0]`` with projected text tokens as cross-attention context.

    Frames are float in [0, 1]; ``text`` [B, N_c, D_text] and ``text_mask`` [B, N_c] are the
    text cache's tokens (padding is zeroed after the projection, so padded slots carry no value).
    """

    saved_format = FORMAT
    saved_name = "pixel world model"
    saved_by = "mowm train-pixel-wm"
    json_default = str  # diffusers' configs may hold values JSON has no type for

    def __init__(self, cfg: PixelWMConfig, unet: nn.Module, codec: LatentCodec, *, text_dim: int,
                 T: int, image_size: int, grid: int) -> None:
        super().__init__()
        self.cfg, self.unet, self.codec = cfg, unet, codec
        self.T, self.image_size, self.grid, self.text_dim = T, image_size, grid, text_dim
        cad = unet.config.cross_attention_dim
        self.text_proj = nn.Linear(text_dim, cad if isinstance(cad, int) else cad[0])
        n_up = len(unet.up_blocks)
        bad = [i for i in cfg.feature_blocks if not 0 <= i < n_up]
        if bad:
            raise ValueError(f"pixel_wm.feature_blocks: {bad} not in 0..{n_up - 1} (up-blocks)")
        self.extra: dict[str, Any] = {}

    @classmethod
    def build(cls, cfg: PixelWMConfig, *, text_dim: int, T: int, image_size: int,
              grid: int) -> PixelWorldModel:
        """A fresh small model (``cfg.pretrained`` null) or SVD img2vid from its local dir."""
        if cfg.pretrained:
            from diffusers import AutoencoderKLTemporalDecoder, UNetSpatioTemporalConditionModel

            p = _check_pretrained(cfg.pretrained)
            unet = UNetSpatioTemporalConditionModel.from_pretrained(p, subfolder="unet",
                                                                    local_files_only=True)
            vae = AutoencoderKLTemporalDecoder.from_pretrained(p, subfolder="vae",
                                                               local_files_only=True)
            codec: LatentCodec = SVDVae(vae)
        else:
            codec = SpaceToDepth(cfg.latent_factor) if cfg.latent == "s2d" else Resize(
                cfg.latent_factor)
            codec.scaling_factor = cfg.scaling_factor
            if image_size % cfg.latent_factor:
                raise ValueError(f"pixel_wm.latent_factor: {cfg.latent_factor} does not divide "
                                 f"clips.image_size {image_size}")
            unet = build_unet(cfg, codec.channels, T, image_size // cfg.latent_factor)
            if cfg.residual:  # an untrained G predicts "no change" (the copy baseline)
                nn.init.zeros_(unet.conv_out.weight)
                nn.init.zeros_(unet.conv_out.bias)
        return cls(cfg, unet, codec, text_dim=text_dim, T=T, image_size=image_size, grid=grid)

    # -------------------------------------------------------------- conditioning
    @property
    def c_low(self) -> int:
        """C_low of eq. 3: the summed channels of the hooked up-blocks."""
        outs = list(reversed(self.unet.config.block_out_channels))  # up-block i's width
        return int(sum(outs[i] for i in self.cfg.feature_blocks))

    def encode_text(self, text: torch.Tensor, text_mask: torch.Tensor) -> torch.Tensor:
        """Text tokens -> ``encoder_hidden_states`` [B, N_c, cross_attention_dim]."""
        return self.text_proj(text.float()) * text_mask[..., None].to(text.dtype)

    def added_time_ids(self, noise_aug: torch.Tensor) -> torch.Tensor:
        """SVD's ``(fps - 1, motion_bucket_id, noise_aug_strength)`` per sample [B, 3]."""
        c = self.cfg
        b = noise_aug.shape[0]
        fixed = noise_aug.new_tensor([c.fps - 1, c.motion_bucket_id]).expand(b, 2)
        return torch.cat([fixed, noise_aug[:, None]], dim=1)

    def encode_frames(self, frames: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """Futures [B, T, 3, H, W] in [0, 1] -> scaled latents [B, T, C, h, w] (the diffusion
        space); with ``cfg.residual`` the latent of the clean conditioning frame ``ref``
        [B, 3, H, W] is subtracted (so the zero latent is "copy x_0")."""
        b, t = frames.shape[:2]
        z = self.codec.encode(frames.flatten(0, 1) * 2 - 1).unflatten(0, (b, t))
        if self.cfg.residual:
            z = z - self.codec.encode(ref * 2 - 1)[:, None]
        return z * self.codec.scaling_factor

    def decode_latents(self, z: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """Scaled latents [B, T, C, h, w] -> frames [B, T, 3, H, W] in [0, 1] (inverse of
        :meth:`encode_frames` for the conditioning frame ``ref``)."""
        b, t = z.shape[:2]
        z = z / self.codec.scaling_factor
        if self.cfg.residual:
            z = z + self.codec.encode(ref * 2 - 1)[:, None]
        x = self.codec.decode(z.flatten(0, 1), num_frames=t)
        return ((x + 1) / 2).clamp(0, 1).unflatten(0, (b, t))

    def condition(self, frame: torch.Tensor, noise_aug: torch.Tensor,
                  generator: torch.Generator | None = None, shared_noise: bool = False
                  ) -> torch.Tensor:
        """SVD's conditioning latent: the frame [B, 3, H, W] in [0, 1] with Gaussian noise of
        std ``noise_aug`` [B] added in [-1, 1] pixel space, encoded (unscaled).
        ``shared_noise``: one noise draw for every item (see :meth:`features`)."""
        x = frame * 2 - 1
        noise = _randn(x.shape, generator, x, shared_noise)
        return self.codec.encode(x + _bcast(noise_aug, x) * noise)

    def denoise(self, z_noisy: torch.Tensor, sigma: torch.Tensor, cond: torch.Tensor,
                context: torch.Tensor, time_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One UNet pass (eq. 1): ``(denoised estimate, raw v output)`` for ``z_noisy`` [B, T, C,
        h, w] at ``sigma`` [B], conditioning latent ``cond`` [B, C, h, w] concatenated per frame."""
        s = edm_scalings(sigma)
        cin = _bcast(s["c_in"], z_noisy)
        x = torch.cat([z_noisy * cin, cond[:, None].expand(-1, z_noisy.shape[1], -1, -1, -1)],
                      dim=2)
        v = self.unet(x, s["c_noise"], encoder_hidden_states=context, added_time_ids=time_ids,
                      return_dict=False)[0]
        return _bcast(s["c_skip"], z_noisy) * z_noisy + _bcast(s["c_out"], z_noisy) * v, v

    # ----------------------------------------------------------------- training
    def forward(self, frames: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Eq. 1 on clips ``frames`` [B, T+1, 3, H, W]: the EDM-weighted denoising loss of the
        T futures, sigma ~ logN(p_mean, p_std^2); the conditioning frame is noise-augmented with
        std ~ logN(cond_aug_mean, cond_aug_std^2), which is also its time id. (SVD's weighted
        x0-error equals the v-error ``||F - v||^2``, the eq. 1 objective in v form.)"""
        c, b, dev = self.cfg, frames.shape[0], frames.device

        def randn(*shape: int) -> torch.Tensor:
            return torch.randn(shape, generator=generator, device=dev)

        with torch.no_grad():
            z0 = self.encode_frames(frames[:, 1:], frames[:, 0])
        aug = (randn(b) * c.cond_aug_std + c.cond_aug_mean).exp()
        with torch.no_grad():
            cond = self.condition(frames[:, 0], aug, generator)
        sigma = (randn(b) * c.p_std + c.p_mean).exp()
        z_noisy = z0 + _bcast(sigma, z0) * randn(*z0.shape)
        denoised, _ = self.denoise(z_noisy, sigma, cond, self.encode_text(text, text_mask),
                                   self.added_time_ids(aug))
        w = edm_scalings(sigma)["weight"]
        return (_bcast(w, z0) * (denoised - z0) ** 2).mean()

    # ---------------------------------------------------------------- inference
    def _start(self, frame: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor,
               generator: torch.Generator | None, shared_noise: bool = False
               ) -> tuple[torch.Tensor, ...]:
        b = frame.shape[0]
        aug = frame.new_full((b,), self.cfg.noise_aug_strength)
        cond = self.condition(frame, aug, generator, shared_noise)
        noise = _randn((b, self.T, *cond.shape[1:]), generator, cond, shared_noise)
        return cond, self.encode_text(text, text_mask), self.added_time_ids(aug), noise

    @contextlib.contextmanager
    def _hooks(self, store: dict[int, torch.Tensor]) -> Iterator[None]:
        def hook(i: int) -> Any:
            def fn(_m: nn.Module, _inp: Any, out: torch.Tensor) -> None:
                store[i] = out
            return fn

        handles = [self.unet.up_blocks[i].register_forward_hook(hook(i))
                   for i in self.cfg.feature_blocks]
        try:
            yield
        finally:
            for h in handles:
                h.remove()

    @torch.no_grad()
    def features(self, frame: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor,
                 generator: torch.Generator | None = None, *, grid: int | None = None,
                 return_denoised: bool = False, shared_noise: bool = False
                 ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Eq. 3: Phi_pixel [B, T, N_s, C_low] of ONE UNet pass at ``cfg.feature_sigma`` (VPP:
        the highest noise level) from seeded noise, the up-blocks ``cfg.feature_blocks`` hooked,
        each bilinearly resized to the ``grid x grid`` token grid (default: the model's,
        ``tokens.grid`` at training) and concatenated on channels (N_s = grid^2).
        ``return_denoised`` also gives that pass's one-step prediction [B, T, 3, H, W].
        ``shared_noise``: every item gets the noise a batch of one would draw from
        ``generator``, so a batch of B items equals B calls on one item each with a fresh
        generator of the same seed (the feature cache and the planner agree)."""
        b = frame.shape[0]
        cond, ctx, ids, noise = self._start(frame, text, text_mask, generator, shared_noise)
        sigma = frame.new_full((b,), self.cfg.feature_sigma)
        store: dict[int, torch.Tensor] = {}
        with self._hooks(store):  # the sampler's convention: z = sqrt(sigma^2 + 1) * noise
            denoised, _ = self.denoise(noise * math.sqrt(self.cfg.feature_sigma**2 + 1), sigma,
                                       cond, ctx, ids)
        g = grid or self.grid
        phi = torch.cat([bilinear_to_grid(store[i], g) for i in self.cfg.feature_blocks],
                        dim=-1).unflatten(0, (b, self.T))
        if return_denoised:
            return phi, self.decode_latents(denoised, frame)
        return phi

    def predict_one_step(self, frame: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor,
                         generator: torch.Generator | None = None) -> torch.Tensor:
        """The future frames [B, T, 3, H, W] of the single pass :meth:`features` makes."""
        return self.features(frame, text, text_mask, generator, return_denoised=True)[1]

    def scheduler(self) -> Any:
        """diffusers' ``EulerDiscreteScheduler`` configured as SVD's (v-prediction, Karras
        sigmas from ``sigma_max`` down to ``sigma_min``)."""
        from diffusers import EulerDiscreteScheduler

        return EulerDiscreteScheduler(**SVD_SCHEDULER, sigma_min=self.cfg.sigma_min,
                                      sigma_max=self.cfg.sigma_max)

    @torch.no_grad()
    def sample(self, frame: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor,
               steps: int | None = None, generator: torch.Generator | None = None
               ) -> torch.Tensor:
        """A multi-step video sample [B, T, 3, H, W] in [0, 1] from the first frame and the
        instruction: SVD's Euler sampler (no classifier-free guidance) over ``steps``
        (default ``cfg.sample_steps``) UNet passes."""
        sched = self.scheduler()
        sched.set_timesteps(steps or self.cfg.sample_steps, device=frame.device)
        cond, ctx, ids, noise = self._start(frame, text, text_mask, generator)
        z = noise * sched.init_noise_sigma
        b = frame.shape[0]
        for t in sched.timesteps:  # t = c_noise = log(sigma) / 4 ("continuous" timesteps)
            inp = sched.scale_model_input(z, t)  # = c_in * z
            x = torch.cat([inp, cond[:, None].expand(-1, self.T, -1, -1, -1)], dim=2)
            v = self.unet(x, t.expand(b), encoder_hidden_states=ctx, added_time_ids=ids,
                          return_dict=False)[0]
            z = sched.step(v, t, z, generator=generator).prev_sample
        return self.decode_latents(z, frame)

    # ------------------------------------------------------------------ saving
    def config_dict(self) -> dict[str, Any]:
        vae = self.codec.vae.config if isinstance(self.codec, SVDVae) else None
        return {"format": FORMAT, "pixel_wm": dataclasses.asdict(self.cfg),
                "unet": dict(self.unet.config), "vae": dict(vae) if vae is not None else None,
                "latent": {"kind": self.codec.kind, "channels": self.codec.channels,
                           "factor": self.codec.factor,
                           "scaling_factor": self.codec.scaling_factor},
                "text_dim": self.text_dim, "T": self.T, "image_size": self.image_size,
                "grid": self.grid, "c_low": self.c_low}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> PixelWorldModel:
        """An untrained G from a ``model_config.json`` mapping: the UNet (and VAE) from their
        saved diffusers configs, no pretrained dir read."""
        from diffusers import AutoencoderKLTemporalDecoder, UNetSpatioTemporalConditionModel

        section = _section(config["pixel_wm"])
        unet = UNetSpatioTemporalConditionModel.from_config(config["unet"])
        lat = config["latent"]
        if lat["kind"] == "vae":
            codec: LatentCodec = SVDVae(AutoencoderKLTemporalDecoder.from_config(config["vae"]))
        else:
            codec = (SpaceToDepth if lat["kind"] == "s2d" else Resize)(int(lat["factor"]))
            codec.scaling_factor = float(lat["scaling_factor"])
        return cls(section, unet, codec, text_dim=config["text_dim"], T=config["T"],
                   image_size=config["image_size"], grid=config["grid"])


def write_model_config(model: PixelWorldModel, out_dir: str | os.PathLike[str],
                       extra: dict[str, Any] | None = None) -> Path:
    """``<out_dir>/model_config.json``: :meth:`PixelWorldModel.config_dict` plus ``extra``."""
    return model.save_config(out_dir, extra)


def save_pixel_wm(model: PixelWorldModel, out_dir: str | os.PathLike[str],
                  extra: dict[str, Any] | None = None) -> Path:
    """Weights (temp file, then rename) and config of ``model`` in ``out_dir``."""
    return model.save_pretrained(out_dir, extra)


def _section(raw: dict[str, Any]) -> PixelWMConfig:
    names = {f.name: f for f in dataclasses.fields(PixelWMConfig)}
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items() if k in names}
    return PixelWMConfig(**kw)


def load_pixel_wm(path: str | os.PathLike[str], device: str | torch.device = "cpu"
                  ) -> PixelWorldModel:
    """Rebuild a saved G from its directory alone (eval mode; no pretrained dir is read)."""
    return PixelWorldModel.from_pretrained(path, device)


__all__ = ["CONFIG_FILE", "FORMAT", "MODEL_FILE", "SVD_SCHEDULER", "LatentCodec",
           "PixelWorldModel", "Resize", "SVDVae", "SpaceToDepth", "bilinear_to_grid",
           "build_unet", "edm_scalings", "load_pixel_wm", "save_pixel_wm", "v_target",
           "write_model_config"]
