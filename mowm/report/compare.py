"""Paired comparisons of two variants' rollouts: bootstrap intervals of avg-len differences.

Every variant meets the same chains (per seed the same sequences file, the same physical initial
states; on the seen split the same chain-to-scene assignment), so the difference of two
variants is measured chain by chain: the pairs are the chains both evaluated, keyed by
(seed, scene, chain index). :func:`paired_bootstrap` resamples those pairs with replacement
(``resamples`` times, a fixed generator) and gives the mean difference of subtasks completed
(= the difference of the avg lens) with its 95 % percentile interval. The interval excludes 0
when the difference is outside what chain-to-chain noise explains.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mowm.eval.results import read_jsonl

# the differences Table 2 reports (a - b): fusion vs its parts, a world model vs none
PAIRS: tuple[tuple[str, str], ...] = (("concat", "pixel_only"), ("concat", "cross_attn"),
                                      ("pixel_only", "none"), ("concat", "latent_only"))
RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def chain_outcomes(results_dir: str | Path) -> dict[tuple[int, str, int], int]:
    """Subtasks completed per chain of a ``rollout-policy`` folder, keyed (seed, scene, index):
    every ``seed_<s>/results.jsonl`` and ``seed_<s>/<scene>/results.jsonl`` below it, or the
    folder's own ``results.jsonl`` (a single ``mowm eval``: seed -1)."""
    root = Path(results_dir)
    out: dict[tuple[int, str, int], int] = {}
    paths = sorted(root.glob("seed_*/**/results.jsonl")) or sorted(root.glob("results.jsonl"))
    for path in paths:
        top = path.relative_to(root).parts[0]
        seed = int(top.removeprefix("seed_")) if top.startswith("seed_") else -1
        records, _ = read_jsonl(path)
        head = next((r for r in records if r.get("kind") == "header"), {})
        scene = str(head.get("scene", ""))
        for r in records:
            if r.get("kind") == "chain":
                out[(seed, scene, int(r["index"]))] = int(r["completed"])
    return out


@dataclass(frozen=True)
class Difference:
    """``a - b`` in avg len over ``pairs`` shared chains, with its 95 % bootstrap interval."""

    a: str
    b: str
    mean: float
    low: float
    high: float
    pairs: int

    @property
    def significant(self) -> bool:
        """The interval excludes 0."""
        return self.low > 0 or self.high < 0

    def as_dict(self) -> dict[str, object]:
        return {"a": self.a, "b": self.b, "diff": round(self.mean, 4), "low": round(self.low, 4),
                "high": round(self.high, 4), "pairs": self.pairs,
                "outside_noise": self.significant}


def paired_bootstrap(a: Mapping[tuple, int], b: Mapping[tuple, int], names: tuple[str, str],
                     resamples: int = RESAMPLES, seed: int = BOOTSTRAP_SEED) -> Difference:
    """The paired bootstrap of ``a - b`` over their shared chain keys.

    Raises:
        ValueError: the two share no chain.
    """
    keys = sorted(set(a) & set(b))
    if not keys:
        raise ValueError(f"{names[0]} and {names[1]} share no evaluated chain")
    d = np.array([a[k] - b[k] for k in keys], dtype=np.float64)
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(resamples, len(d)))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return Difference(names[0], names[1], float(d.mean()), float(low), float(high), len(d))


def differences(dirs: Mapping[str, Path],
                pairs: tuple[tuple[str, str], ...] = PAIRS) -> list[Difference]:
    """:func:`paired_bootstrap` of every pair whose two variants have results in ``dirs``."""
    outcomes = {v: chain_outcomes(d) for v, d in dirs.items()}
    return [paired_bootstrap(outcomes[a], outcomes[b], (a, b)) for a, b in pairs
            if a in outcomes and b in outcomes]


__all__ = ["PAIRS", "Difference", "chain_outcomes", "differences", "paired_bootstrap"]
