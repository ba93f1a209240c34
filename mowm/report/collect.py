"""Our measured rows: each policy variant's CALVIN-protocol results, as mean and spread.

A variant's rollouts (``rollout_policy``) write ``<results>/eval/mowm_<variant>_<scene>/
results.json`` (the summary, :func:`mowm.eval.results.summarize`). When it carries ``seeds``
(a list of ``{seed, num_sequences, sr1..sr5, avg_len}``, :mod:`mowm.eval.seeded`), a row is the
mean and the sample standard deviation (ddof 1) over seeds, and its chain count the sum over
seeds. Otherwise the row is the single evaluation, with the standard error of the average length
over the chains of the ``results.jsonl`` beside it (a header, then one line per chain):
``std(completed) / sqrt(n)``, ``completed`` = subtasks done in a chain.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.eval.results import read_jsonl
from mowm.paths import POLICY_PREFIX, eval_dir, eval_tasks_dir, policy_dir

TRAINER_STATE = "trainer_state.json"  # the policy's trainer summary: holds its MLflow run id
# Table 1's measured rows, in the paper's order of increasing fusion (names of policy.variants),
# then the privileged-state diagnostic
TABLE1_ORDER = ("none", "pixel_only", "latent_only", "cross_attn", "concat", "adaptive",
                "state")
LABELS = {
    "none": "no world model (current-frame CNN)",
    "pixel_only": "pixel WM features only",
    "latent_only": "latent WM features only",
    "cross_attn": "MoWM, cross-attention fusion",
    "concat": "MoWM, concat fusion (eq. 4-6)",
    "adaptive": "MoWM, adaptive fusion",
    "state": "diagnostic: privileged state (robot_obs + scene_obs, no images)",
}


@dataclass(frozen=True)
class Stat:
    """A value and its spread (None: no spread is known)."""

    mean: float
    spread: float | None = None


@dataclass(frozen=True, kw_only=True)
class MeasuredRow:
    """One variant's measured row of Table 1 / Table 2."""

    variant: str
    label: str
    sr: tuple[Stat, ...]
    avg_len: Stat
    num_sequences: int  # chains evaluated in all (summed over seeds)
    seeds: tuple[int, ...]  # empty: a single evaluation without a per-seed breakdown
    spread_kind: str  # "std over seeds" | "s.e. over chains" | "none"
    results: Path
    run_id: str | None = None


SPLITS = ("seen", "unseen")  # the ladder: training scenes (new states, new chains), then D


def variant_results_dir(params: Params, variant: str, split: str = "unseen") -> Path:
    """``<results>/eval/mowm_<variant>_<eval.scene>`` (``rollout_policy``) or, for the seen
    split, ``<results>/eval/mowm_<variant>_seen`` (``rollout_policy_seen``)."""
    where = params.eval.scene if split == "unseen" else "seen"
    return eval_dir(params, f"{POLICY_PREFIX}{variant}", where)


def tasks_results_dir(params: Params, variant: str) -> Path:
    """``<results>/eval_tasks/mowm_<variant>``: what ``eval_tasks`` writes."""
    return eval_tasks_dir(params, f"{POLICY_PREFIX}{variant}")


def collect_tasks(params: Params, variants: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Each variant's single-task summary (``mowm eval-tasks``'s results.json)."""
    out = {}
    for v in variants:
        f = tasks_results_dir(params, v) / "results.json"
        if not f.is_file():
            raise FileNotFoundError(f"{f}: missing results file (run the eval_tasks stage)")
        out[v] = _read_json(f)
    return out


def table1_variants(params: Params) -> list[str]:
    """The variants of ``policy.variants`` in Table 1's order (unknown names last)."""
    listed = list(params.policy.variants)
    return [v for v in TABLE1_ORDER if v in listed] + [v for v in listed if v not in TABLE1_ORDER]


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing results file (run the rollout_policy stage)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as e:
        raise ValueError(f"{path}: not JSON: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a JSON object")
    return data


def chain_completed(jsonl: Path) -> list[int]:
    """Subtasks done in each chain of ``jsonl`` (``completed``, else its leading successes)."""
    if not jsonl.is_file():
        raise FileNotFoundError(f"{jsonl}: missing results file (run the rollout_policy stage)")
    records, _ = read_jsonl(jsonl)
    done = []
    for rec in records:
        if rec.get("kind") != "chain":
            continue
        if "completed" in rec:
            done.append(int(rec["completed"]))
        else:
            n = 0
            for ok in rec["successes"]:
                if not ok:
                    break
                n += 1
            done.append(n)
    return done


def standard_error(values: Sequence[float]) -> float | None:
    """``std(values, ddof=1) / sqrt(n)``; None for fewer than two values."""
    if len(values) < 2:
        return None
    return statistics.stdev(values) / math.sqrt(len(values))


def mean_std(values: Sequence[float]) -> Stat:
    """Mean and sample standard deviation (ddof=1; None for a single value)."""
    vals = [float(v) for v in values]
    return Stat(statistics.fmean(vals), statistics.stdev(vals) if len(vals) > 1 else None)


def _key(data: Mapping[str, Any], key: str, where: Path) -> Any:
    if key not in data:
        raise KeyError(f"{where}: no key {key!r}")
    return data[key]


def summarize_variant(variant: str, results_json: Path, results_jsonl: Path,
                      chain_length: int = 5) -> MeasuredRow:
    """The measured row of one variant from its two results files.

    Raises:
        FileNotFoundError: a results file is missing (the message names it).
        KeyError / ValueError: a file lacks a key, or the two files disagree on the chain count.
    """
    data = _read_json(results_json)
    srs = [f"sr{i}" for i in range(1, chain_length + 1)]
    seeds = data.get("seeds")
    if seeds:
        per = [{k: _key(s, k, results_json) for k in ("seed", "num_sequences", *srs, "avg_len")}
               for s in seeds]
        return MeasuredRow(
            variant=variant, label=LABELS.get(variant, variant),
            sr=tuple(mean_std([s[k] for s in per]) for k in srs),
            avg_len=mean_std([s["avg_len"] for s in per]),
            num_sequences=sum(int(s["num_sequences"]) for s in per),
            seeds=tuple(int(s["seed"]) for s in per), spread_kind="std over seeds",
            results=results_json)
    done = chain_completed(results_jsonl)
    n = int(_key(data, "num_sequences", results_json))
    if len(done) != n:
        raise ValueError(f"{results_jsonl}: {len(done)} chains, but {results_json} counts {n}")
    se = standard_error(done)
    return MeasuredRow(
        variant=variant, label=LABELS.get(variant, variant),
        sr=tuple(Stat(float(_key(data, k, results_json))) for k in srs),
        avg_len=Stat(float(_key(data, "avg_len", results_json)), se), num_sequences=n,
        seeds=(), spread_kind="s.e. over chains" if se is not None else "none",
        results=results_json)


def training_run_id(params: Params, variant: str) -> str | None:
    """The MLflow run id of the variant's training (``run_id`` of its ``trainer_state.json``,
    which :class:`mowm.train.Trainer` writes); None when absent."""
    path = policy_dir(params, variant) / TRAINER_STATE
    if not path.is_file():
        return None
    try:
        run_id = json.loads(path.read_text(encoding="utf-8")).get("run_id")
    except ValueError:
        return None
    return str(run_id) if run_id else None


def collect_rows(params: Params, variants: Sequence[str] | None = None,
                 split: str = "unseen") -> list[MeasuredRow]:
    """Measured rows of ``variants`` (default: :func:`table1_variants`) on ``split``, with run
    ids. Every results file is checked before any row is made, so a missing one fails first.
    """
    names = list(variants) if variants is not None else table1_variants(params)
    files = [(v, variant_results_dir(params, v, split)) for v in names]
    for _, d in files:
        needed = ["results.json"]
        if (d / "results.json").is_file() and not _read_json(d / "results.json").get("seeds"):
            needed.append("results.jsonl")  # a single evaluation: its chains give the spread
        for name in needed:
            if not (d / name).is_file():
                raise FileNotFoundError(f"{d / name}: missing results file (run the "
                                        "rollout_policy stage)")
    rows = []
    for v, d in files:
        row = summarize_variant(v, d / "results.json", d / "results.jsonl",
                                params.eval.chain_length)
        rows.append(dataclasses.replace(row, run_id=training_run_id(params, v)))
    return rows


def git_commit(cwd: str | Path = ".", ignore: tuple[str | Path, ...] = ()) -> str:
    """``git rev-parse HEAD`` (``+dirty`` when tracked files differ, those below ``ignore``
    aside: the report's own folder, which the workflow deletes before it renders it anew);
    ``unknown`` outside git."""
    excludes = [f":(exclude){Path(p).as_posix()}" for p in ignore]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                ".", *excludes],
                               cwd=cwd, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty.strip() else "")


__all__ = ["LABELS", "SPLITS", "TABLE1_ORDER", "MeasuredRow", "Stat", "chain_completed",
           "collect_rows", "collect_tasks", "git_commit", "mean_std",
           "standard_error", "summarize_variant", "table1_variants",
           "tasks_results_dir", "training_run_id", "variant_results_dir"]
