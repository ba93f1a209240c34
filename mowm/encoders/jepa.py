"""JEPA pre-training of the small V-JEPA 2 encoder (V-JEPA's objective, on stills).

:class:`JEPA` holds the online ``VJEPA2Model`` (its encoder is the context encoder, its
predictor the predictor), an EMA copy of the encoder (the target encoder) and the EMA step
counter. One training step on a batch of stills, each randomly crop-resized first as V-JEPA 2
augments its clips (:func:`random_resized_crop`; on a fixed sim table it keeps the encoder
from settling on the static layout):

1. :func:`sample_block_masks`: the masked (target) tokens are the union of ``mask_blocks``
   random rectangles on the patch grid covering about ``mask_ratio`` of it; the rest are the
   context. Counts are cut to the batch minimum so the index tensors stack (as V-JEPA does);
   a token cut from either set is neither seen nor predicted.
2. :meth:`JEPA.encode_context`: the context encoder sees only the visible tokens (patch
   embedding, then the gathered tokens through the layers with their own grid positions for
   RoPE). transformers' ``VJEPA2Model.forward`` masks after the encoder, so its context tokens
   have attended to the targets; this path never reads a masked token.
3. :meth:`JEPA.encode_targets`: the target encoder encodes the full image without gradient;
   its features are layer-normed (no affine), as V-JEPA does, then the masked ones gathered.
4. ``VJEPA2Predictor`` predicts the targets from the context encodings (scattered back to full
   length, since it gathers them with ``context_mask`` itself) and the target positions; the
   loss is the L1 distance ``mean |P(s_ctx) - sg(LN(s_tgt))|``.

The target follows the online encoder by EMA, ``theta_tgt <- m theta_tgt + (1 - m) theta``,
with ``m`` linear from ``ema_start`` to ``ema_end`` over the training steps. The trainer has no
post-step hook, so :func:`jepa_loss` calls :meth:`JEPA.update_target` at the start of every
training step: from the current online weights, i.e. after the previous optimiser step. The
counter is a buffer, so checkpoints carry it and a resumed run continues the schedule exactly.
"""

from __future__ import annotations

import copy
import math
import os
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn
from transformers import VJEPA2Config, VJEPA2Model

from mowm.encoders.vjepa import native_grid, to_tubelet

MASK_TOLERANCE = 1  # accepted |masked tokens - round(mask_ratio * N)| of one sample's union
MASK_TRIES = 100
ASPECT = (0.5, 2.0)  # log-uniform aspect ratio (h / w) of a mask block
CROP_SCALE = (0.3, 1.0)  # V-JEPA 2's random resized crop: area fraction and aspect ratio
CROP_RATIO = (0.75, 1.35)


def _rand(generator: torch.Generator | None) -> float:
    return float(torch.rand((), generator=generator))


def _block_union(grid: int, mask_ratio: float, blocks: int,
                 generator: torch.Generator | None) -> torch.Tensor:
    """One sample's union of ``blocks`` random rectangles, bool [grid, grid]. Each block's area
    is ``a0 * U(0.7, 1.3)`` of the grid, with ``a0 = 1 - (1 - mask_ratio)^(1 / blocks)`` (the
    union of independent blocks then covers about ``mask_ratio``)."""
    n = grid * grid
    a0 = 1.0 - (1.0 - mask_ratio) ** (1.0 / blocks)
    lo, hi = math.log(ASPECT[0]), math.log(ASPECT[1])
    mask = torch.zeros(grid, grid, dtype=torch.bool)
    for _ in range(blocks):
        area = a0 * n * (0.7 + 0.6 * _rand(generator))
        ar = math.exp(lo + (hi - lo) * _rand(generator))
        h = min(grid, max(1, round(math.sqrt(area * ar))))
        w = min(grid, max(1, round(math.sqrt(area / ar))))
        top = int(torch.randint(0, grid - h + 1, (), generator=generator))
        left = int(torch.randint(0, grid - w + 1, (), generator=generator))
        mask[top:top + h, left:left + w] = True
    return mask


def _subset(idx: torch.Tensor, k: int, generator: torch.Generator | None) -> torch.Tensor:
    """``k`` of the indices ``idx`` chosen at random, sorted."""
    if len(idx) == k:
        return idx
    keep = torch.randperm(len(idx), generator=generator)[:k]
    return idx[keep].sort().values


def sample_block_masks(batch: int, grid: int, mask_ratio: float, blocks: int,
                       generator: torch.Generator | None = None) -> tuple[torch.Tensor,
                                                                         torch.Tensor]:
    """Context and target token indices, long ``[batch, N_ctx]`` and ``[batch, N_tgt]`` (sorted
    row-major positions on the ``grid x grid`` patch grid, disjoint within a sample).

    Per sample the block union is redrawn (up to ``MASK_TRIES`` times, keeping the closest)
    until it masks ``round(mask_ratio * N)`` tokens give or take ``MASK_TOLERANCE``, both sets
    non-empty; then both sets are cut at random to the batch's smallest count so they stack.
    """
    n = grid * grid
    want = round(mask_ratio * n)
    unions = []
    for _ in range(batch):
        best, best_err = None, math.inf
        for _ in range(MASK_TRIES):
            m = _block_union(grid, mask_ratio, blocks, generator).flatten()
            count = int(m.sum())
            err = abs(count - want) if 0 < count < n else math.inf
            if err < best_err:
                best, best_err = m, err
            if err <= MASK_TOLERANCE:
                break
        if best is None:  # a 1x1 grid: nothing to split
            raise ValueError(f"a {grid}x{grid} patch grid cannot be split into context and "
                             "targets")
        unions.append(best)
    masked = torch.stack(unions)
    n_tgt = int(masked.sum(1).min())
    n_ctx = int((~masked).sum(1).min())
    ctx = torch.stack([_subset(torch.nonzero(~m).flatten(), n_ctx, generator) for m in masked])
    tgt = torch.stack([_subset(torch.nonzero(m).flatten(), n_tgt, generator) for m in masked])
    return ctx, tgt


def random_resized_crop(images: torch.Tensor, scale: tuple[float, float] = CROP_SCALE,
                        ratio: tuple[float, float] = CROP_RATIO,
                        generator: torch.Generator | None = None) -> torch.Tensor:
    """V-JEPA 2's training augmentation, batched: each image [B, 3, H, W] is cropped to a
    random box of area fraction ``U(scale)`` and aspect ratio log-``U(ratio)`` (clipped to the
    image) and resized back to H x W (bilinear, via ``grid_sample``)."""
    b = images.shape[0]
    u = torch.rand(b, 4, generator=generator).to(images)
    area = scale[0] + (scale[1] - scale[0]) * u[:, 0]
    ar = torch.exp(math.log(ratio[0]) + (math.log(ratio[1]) - math.log(ratio[0])) * u[:, 1])
    w, h = (area * ar).sqrt().clamp(max=1.0), (area / ar).sqrt().clamp(max=1.0)
    theta = torch.zeros(b, 2, 3, dtype=images.dtype, device=images.device)
    theta[:, 0, 0], theta[:, 1, 1] = w, h  # half-sizes in [-1, 1] coordinates
    theta[:, 0, 2], theta[:, 1, 2] = (2 * u[:, 2] - 1) * (1 - w), (2 * u[:, 3] - 1) * (1 - h)
    grid = F.affine_grid(theta, list(images.shape), align_corners=False)
    return F.grid_sample(images, grid, mode="bilinear", padding_mode="border",
                         align_corners=False)


def gather_tokens(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x[b, idx[b]]``: tokens [B, N, D] at indices [B, K] -> [B, K, D]."""
    return torch.gather(x, 1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))


def ema_momentum(step: int, start: float, end: float, total: int) -> float:
    """EMA momentum after optimiser step ``step`` (0-based): linear from ``start`` at step 0 to
    ``end`` at step ``total`` (V-JEPA's schedule), constant afterwards."""
    if total <= 0:
        return end
    return start + (end - start) * min(step, total) / total


class JEPA(nn.Module):
    """Online ``VJEPA2Model`` (context encoder + predictor) and its EMA target encoder."""

    def __init__(self, config: VJEPA2Config, *, mask_ratio: float = 0.6, mask_blocks: int = 2,
                 ema_start: float = 0.996, ema_end: float = 1.0, total_steps: int = 1,
                 crop_scale: tuple[float, float] | None = CROP_SCALE) -> None:
        super().__init__()
        self.online = VJEPA2Model(config)
        self.target = copy.deepcopy(self.online.encoder)
        self.target.requires_grad_(False)
        self.mask_ratio, self.mask_blocks = mask_ratio, mask_blocks
        self.ema_start, self.ema_end, self.total_steps = ema_start, ema_end, total_steps
        self.crop_scale = crop_scale  # training augmentation (None: off)
        self.grid = native_grid(config)
        self.register_buffer("ema_steps", torch.zeros((), dtype=torch.long))

    @property
    def config(self) -> VJEPA2Config:
        return self.online.config

    # ------------------------------------------------------------------------ EMA
    def momentum(self, step: int) -> float:
        """:func:`ema_momentum` of this module's schedule."""
        return ema_momentum(step, self.ema_start, self.ema_end, self.total_steps)

    @torch.no_grad()
    def update_target(self) -> float:
        """Call ``k`` (k = ``ema_steps``, the steps taken so far): for k > 0,
        ``theta_tgt <- m theta_tgt + (1 - m) theta`` with ``m = momentum(k - 1)``, the momentum
        of the optimiser step just taken; then ``ema_steps += 1``. Returns ``m`` (1 at k = 0)."""
        k = int(self.ema_steps)
        m = 1.0
        if k > 0:
            m = self.momentum(k - 1)
            tgt = list(self.target.parameters())
            src = [p.detach() for p in self.online.encoder.parameters()]
            torch._foreach_mul_(tgt, m)
            torch._foreach_add_(tgt, src, alpha=1.0 - m)
        self.ema_steps += 1
        return m

    # --------------------------------------------------------------------- forward
    def encode_context(self, videos: torch.Tensor, ctx: torch.Tensor) -> torch.Tensor:
        """Context encoder on the visible tokens only: ``videos`` [B, T, 3, S, S], ``ctx``
        [B, N_ctx] -> [B, N_ctx, D]. The patch embedding is per patch, so embedding all and
        gathering the visible ones equals embedding only those; the layers get ``ctx`` as the
        tokens' positions for RoPE."""
        enc = self.online.encoder
        x = gather_tokens(enc.embeddings(videos), ctx)
        for layer in enc.layer:
            x = layer(x, ctx)[0]
        return enc.layernorm(x)

    @torch.no_grad()
    def encode_targets(self, videos: torch.Tensor, tgt: torch.Tensor) -> torch.Tensor:
        """Target encoder on the full image (no gradient), features layer-normed without
        affine as V-JEPA does, then the target tokens gathered: [B, N_tgt, D]."""
        h = self.target(pixel_values_videos=videos).last_hidden_state
        return gather_tokens(F.layer_norm(h, (h.shape[-1],)), tgt)

    def predict(self, context: torch.Tensor, ctx: torch.Tensor,
                tgt: torch.Tensor) -> torch.Tensor:
        """``VJEPA2Predictor`` on the context encodings [B, N_ctx, D] -> predictions of the
        targets [B, N_tgt, D]. It takes full-length states and gathers ``ctx`` itself, so the
        encodings are scattered back to their positions (zeros elsewhere, never read)."""
        b, _, d = context.shape
        full = context.new_zeros(b, self.grid * self.grid, d).scatter(
            1, ctx.unsqueeze(-1).expand(-1, -1, d), context)
        return self.online.predictor(full, [ctx], [tgt]).last_hidden_state

    def forward(self, images: torch.Tensor, generator: torch.Generator | None = None,
                masks: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[
            torch.Tensor, dict[str, float]]:
        """JEPA loss of stills [B, 3, H, W] in [0, 1]: ``mean |P(E(x_ctx)) - sg(LN(E_tgt(x))
        [tgt])|`` (masks drawn with ``generator``, or given). Does not update the EMA."""
        videos = to_tubelet(images, self.config)
        if masks is None:
            masks = sample_block_masks(images.shape[0], self.grid, self.mask_ratio,
                                       self.mask_blocks, generator)
        ctx, tgt = (m.to(images.device) for m in masks)
        targets = self.encode_targets(videos, tgt)
        pred = self.predict(self.encode_context(videos, ctx), ctx, tgt)
        loss = (pred - targets).abs().mean()
        return loss, {"ctx_tokens": float(ctx.shape[1]), "tgt_tokens": float(tgt.shape[1]),
                      "pred_std": float(pred.detach().std(1).mean())}

    # ------------------------------------------------------------------------ save
    def export_encoder(self, which: str = "target") -> VJEPA2Model:
        """A standalone ``VJEPA2Model``: the online predictor with the ``target`` (EMA)
        encoder, the one V-JEPA releases and its frozen evaluations read, or the ``online``
        encoder. On our frames the target's tokens probe better (``scene_obs`` R^2 0.38 vs
        0.21 after 350 steps in one measurement)."""
        if which not in ("target", "online"):
            raise ValueError(f"which must be target|online, got {which!r}")
        model = copy.deepcopy(self.online)
        if which == "target":
            model.encoder.load_state_dict(self.target.state_dict())
        return model.requires_grad_(False).eval()

    def save_encoder(self, path: str | os.PathLike[str], which: str = "target") -> None:
        """:meth:`export_encoder` as a ``save_pretrained`` directory (config.json +
        model.safetensors), what :func:`~mowm.encoders.vjepa.load_encoder` reads."""
        self.export_encoder(which).save_pretrained(str(path))


def unwrap(model: nn.Module) -> JEPA:
    """The :class:`JEPA` inside a (possibly DDP-wrapped) model."""
    inner = model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model
    if not isinstance(inner, JEPA):
        raise TypeError(f"expected a JEPA module, got {type(inner).__name__}")
    return inner


def jepa_loss(model: nn.Module, batch: torch.Tensor) -> tuple[torch.Tensor, dict[str, Any]]:
    """The trainer's ``loss_fn``: EMA update from the current online weights (the previous
    step's result), V-JEPA 2's random resized crop of the stills (unless ``crop_scale`` is
    None), then the JEPA loss through ``model``'s forward (so DDP syncs gradients)."""
    jepa = unwrap(model)
    m = jepa.update_target()
    if jepa.crop_scale is not None:
        batch = random_resized_crop(batch, jepa.crop_scale)
    loss, metrics = model(batch)
    return loss, {**metrics, "ema_momentum": m}


__all__ = ["CROP_RATIO", "CROP_SCALE", "JEPA", "ema_momentum", "gather_tokens", "jepa_loss",
           "random_resized_crop", "sample_block_masks", "unwrap"]
