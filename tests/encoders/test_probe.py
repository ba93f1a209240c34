"""Tests for mowm.encoders.probe: the block split and the closed-form ridge probe."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mowm.encoders.probe import block_split, probe_r2, probe_rows, ridge_fit


def test_block_split_contiguous_spread_with_gaps() -> None:
    fit, test = block_split(1000, holdout=0.2, blocks=5, gap=3)
    assert not set(fit) & set(test)
    assert len(test) == 200 and len(fit) == 1000 - 200 - 5 * 3 - 4 * 3
    segments = np.split(test, np.flatnonzero(np.diff(test) > 1) + 1)
    assert len(segments) == 5 and all(len(s) == 40 for s in segments)
    assert min(np.abs(fit[:, None] - test[None, :]).min(1)) > 3  # gap frames dropped
    assert segments[0][0] < 200 and segments[-1][-1] == 999  # spread over the sequence
    fit, test = block_split(30)
    assert len(test) >= 2 and len(fit) >= 2
    with pytest.raises(ValueError, match="too few"):
        block_split(3)


def test_probe_rows_spread_and_ordered() -> None:
    assert probe_rows(10, 20).tolist() == list(range(10))
    rows = probe_rows(1000, 100)
    assert len(rows) == 100 and rows[0] == 0 and rows[-1] == 999 and np.all(np.diff(rows) > 0)


def test_linear_target_is_recovered() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 20)) * rng.uniform(0.1, 10, size=20) + 3.0
    y = x @ rng.normal(size=(20, 3)) + 0.01 * rng.normal(size=(400, 3))
    res = probe_r2(x, y, ridge=1e-6)
    assert res.r2 > 0.999 and res.dims == [0, 1, 2] and res.n_test == 80


def test_constant_dims_are_not_scored() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 8))
    y = np.stack([x[:, 0] - x[:, 1], np.full(200, 0.7), x[:, 2] * 2], axis=1)
    res = probe_r2(x, y, ridge=1e-6)
    assert res.dims == [0, 2] and res.r2_per_dim[1] is None and res.r2 > 0.999


def test_noise_target_scores_about_zero_or_less() -> None:
    rng = np.random.default_rng(2)
    res = probe_r2(rng.normal(size=(300, 10)), rng.normal(size=(300, 2)), ridge=1.0)
    assert res.r2 < 0.1


def test_dual_form_equals_primal() -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(10, 30, generator=g, dtype=torch.float64)
    y = torch.randn(10, 2, generator=g, dtype=torch.float64)
    w = ridge_fit(x, y, 0.5)
    primal = torch.linalg.solve(x.T @ x + 10 * 0.5 * torch.eye(30, dtype=torch.float64),
                                x.T @ y)
    torch.testing.assert_close(w, primal)
