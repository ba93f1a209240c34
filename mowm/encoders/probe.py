"""Linear probe of frozen encoder tokens: does an encoder's output carry the scene state?

Features are the flattened pooled tokens of a frame (``[grid*grid*D]``, what the world models
read); targets are the frame's ``scene_obs`` (CALVIN's 24 scene dims; AgileX's clips have none,
and their 14 joint angles are the target). A ridge regression on
standardised features is fit in closed form on one part of the frames and scored by R^2 on a
held-out part. Consecutive frames are near-duplicates, so the split is by contiguous blocks of
the frame order (:func:`block_split`), never by random frames; target dims that are (nearly)
constant on either part are left out of the score.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

MIN_STD = 1e-2  # a target dim with a smaller std on the fit or held-out part is not scored


@dataclass(frozen=True)
class ProbeResult:
    """Held-out R^2 of a linear probe: ``r2`` is the mean over the scored target dims."""

    r2: float
    r2_per_dim: list[float | None]  # None: dim not scored (constant)
    dims: list[int]
    n_fit: int
    n_test: int
    ridge: float

    def as_dict(self) -> dict:
        return asdict(self)


def block_split(n: int, *, holdout: float = 0.2, blocks: int = 20,
                gap: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(fit, test)`` indices of ``n`` ordered frames: the order is cut into ``blocks``
    contiguous chunks (fewer when short) and the last ``holdout`` fraction of each chunk is
    held out, so held-out frames are contiguous segments spread over the whole sequence; the
    ``gap`` frames on either side of each held-out segment are dropped from the fit part."""
    if not 0.0 < holdout < 1.0:
        raise ValueError(f"holdout {holdout} not in (0, 1)")
    blocks = max(1, min(blocks, n // 20))
    edges = np.linspace(0, n, blocks + 1).round().astype(int)
    role = np.zeros(n, dtype=np.int8)  # 0 fit, 1 test, 2 dropped
    for s, e in zip(edges[:-1], edges[1:], strict=True):
        k = max(1, round((e - s) * holdout))
        t0 = e - k
        role[max(s, t0 - gap):t0] = 2
        role[t0:e] = 1
        after = role[e:e + gap]  # a view: the start of the next chunk
        after[after == 0] = 2
    fit, test = np.flatnonzero(role == 0), np.flatnonzero(role == 1)
    if len(fit) < 2 or len(test) < 2:
        raise ValueError(f"{n} frames are too few for a probe split")
    return fit, test


def ridge_fit(x: torch.Tensor, y: torch.Tensor, ridge: float) -> torch.Tensor:
    """``W`` minimising ``||x W - y||^2 / n + ridge ||W||^2`` for centred ``x`` [n, d], ``y``
    [n, k]: the primal solve ``(x^T x + n ridge I)^-1 x^T y`` when d <= n, else the same
    solution in dual form ``x^T (x x^T + n ridge I)^-1 y``."""
    n, d = x.shape
    lam = n * ridge
    if d <= n:
        a = x.T @ x + lam * torch.eye(d, dtype=x.dtype)
        return torch.linalg.solve(a, x.T @ y)
    a = x @ x.T + lam * torch.eye(n, dtype=x.dtype)
    return x.T @ torch.linalg.solve(a, y)


def probe_r2(features: np.ndarray | torch.Tensor, targets: np.ndarray | torch.Tensor, *,
             ridge: float = 1.0, holdout: float = 0.2, blocks: int = 20, gap: int = 2,
             min_std: float = MIN_STD) -> ProbeResult:
    """Held-out R^2 of a ridge probe ``features`` [F, d] -> ``targets`` [F, k] (rows in frame
    order): features standardised and targets centred with the fit part's statistics; per dim
    ``R^2 = 1 - sum (y - y_hat)^2 / sum (y - mean_test y)^2``, averaged over the dims whose std
    is at least ``min_std`` on both parts."""
    x = torch.as_tensor(np.asarray(features, dtype=np.float64)).flatten(1)
    y = torch.as_tensor(np.asarray(targets, dtype=np.float64))
    if y.ndim == 1:
        y = y[:, None]
    if len(x) != len(y):
        raise ValueError(f"{len(x)} feature rows but {len(y)} target rows")
    fit, test = block_split(len(x), holdout=holdout, blocks=blocks, gap=gap)
    xf, yf, xt, yt = x[fit], y[fit], x[test], y[test]
    mu, sd = xf.mean(0), xf.std(0)
    sd = torch.where(sd > 1e-8, sd, torch.ones_like(sd))
    xf, xt = (xf - mu) / sd, (xt - mu) / sd
    keep = (yf.std(0) >= min_std) & (yt.std(0) >= min_std)
    dims = torch.nonzero(keep).flatten().tolist()
    per_dim: list[float | None] = [None] * y.shape[1]
    if not dims:
        raise ValueError("every target dim is constant on the fit or held-out frames")
    ym, ysd = yf[:, dims].mean(0), yf[:, dims].std(0)
    w = ridge_fit(xf, (yf[:, dims] - ym) / ysd, ridge)
    pred = (xt @ w) * ysd + ym
    truth = yt[:, dims]
    sse = ((truth - pred) ** 2).sum(0)
    sst = ((truth - truth.mean(0)) ** 2).sum(0)
    r2 = 1.0 - sse / sst
    for j, v in zip(dims, r2.tolist(), strict=True):
        per_dim[j] = float(v)
    return ProbeResult(r2=float(r2.mean()), r2_per_dim=per_dim, dims=dims, n_fit=len(fit),
                       n_test=len(test), ridge=ridge)


def probe_rows(n_frames: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` frame-store rows spread evenly over ``0..n_frames-1`` (in
    order), so the probe sees every part of the split."""
    if n_frames <= max_frames:
        return np.arange(n_frames)
    return np.unique(np.linspace(0, n_frames - 1, max_frames).round().astype(np.int64))


@torch.no_grad()
def token_features(model, frames: np.ndarray, grid: int | None,
                   batch_size: int = 64) -> np.ndarray:
    """Flattened pooled tokens of uint8 frames [F, H, W, 3] (via
    :func:`~mowm.encoders.vjepa.encode_frames`): float32 [F, grid*grid*D]."""
    from mowm.encoders.vjepa import encode_frames

    model.eval()
    out = []
    for i in range(0, len(frames), batch_size):
        x = torch.from_numpy(np.ascontiguousarray(frames[i:i + batch_size]))
        x = x.permute(0, 3, 1, 2).float().div_(255.0)
        out.append(encode_frames(model, x, grid).flatten(1).float().cpu().numpy())
    return np.concatenate(out)


__all__ = ["MIN_STD", "ProbeResult", "block_split", "probe_r2", "probe_rows", "ridge_fit",
           "token_features"]
