"""Where each stage's artifacts live (one place, so rules, stages and readers agree).

Every stage writes under ``<root>/<base.profile>/`` so the smoke profile never replaces the
default's artifacts. Checkpoints of a training stage live in ``checkpoints/<stage>/<profile>``,
outside the stage's declared output: Snakemake and DVC delete a stage's outputs before they
rerun it, and a killed run must find its checkpoints to resume.
"""

from __future__ import annotations

import os
from pathlib import Path

from mowm.config import Params, TrainSection

SPLITS = ("training", "validation")  # CALVIN's split names; validation is the unseen scene
CHECKPOINTS = Path("checkpoints")
RESULTS = Path("results")
REPORTS = Path("reports")
SEQUENCES = RESULTS / "sequences"  # the evaluation chains, shared by every profile
POLICY_PREFIX = "mowm_"  # a trained variant V is the policy mowm_V (``mowm eval --policy``)


def clips_dir(params: Params, root: str | os.PathLike[str] | None = None) -> Path:
    """``<clips.root>/<profile>`` (or ``<root>/<profile>``): what ``preprocess`` writes."""
    return Path(params.clips.root if root is None else root) / params.base.profile


def clips_split(params: Params, split: str) -> Path:
    """``<clips.root>/<profile>/<split>``: what :class:`mowm.data.clips.ClipDataset` reads."""
    return clips_dir(params) / split


def text_file(params: Params) -> Path:
    """``<text.root>/<profile>/text_embeddings.npz`` (``mowm embed-text``)."""
    return Path(params.text.root) / params.base.profile / "text_embeddings.npz"


def tokens_root(params: Params) -> Path:
    """``<tokens.root>/<profile>`` (``mowm cache-tokens``; one subdirectory per split)."""
    return Path(params.tokens.root) / params.base.profile


def tokens_split(params: Params, split: str) -> Path:
    return tokens_root(params) / split


def features_root(params: Params) -> Path:
    """``<features.root>/<profile>`` (``mowm cache-features``; one subdirectory per split)."""
    return Path(params.features.root) / params.base.profile


def features_dir(params: Params, split: str) -> Path:
    return features_root(params) / split


def model_dir(section: TrainSection, params: Params) -> Path:
    """``<section.out>/<profile>``: a training stage's final model and metrics."""
    return Path(section.out) / params.base.profile


def ckpt_dir(stage: str, params: Params) -> Path:
    """``checkpoints/<stage>/<profile>``: a training stage's resumable checkpoints."""
    return CHECKPOINTS / stage / params.base.profile


def encoder_dir(params: Params) -> Path:
    """The frozen V-JEPA 2 encoder (``VJEPA2Model.from_pretrained`` directory): the local
    checkpoint named by ``encoder.pretrained``, else the one ``pretrain_encoder`` wrote."""
    if params.encoder.pretrained:
        return Path(params.encoder.pretrained)
    return model_dir(params.pretrain_encoder, params) / "encoder"


def policy_dir(params: Params, variant: str) -> Path:
    """``<policy.out>/<profile>/<variant>``: what ``train-policy --variant`` writes."""
    return model_dir(params.policy, params) / variant


def pixel_viz_dir(params: Params) -> Path:
    """``<pixel_wm.viz_out>/<profile>``: the pixel world model's strips and metrics."""
    return Path(params.pixel_wm.viz_out) / params.base.profile


def results_root(params: Params) -> Path:
    """``results`` for the default profile, ``results/<profile>`` otherwise (the Snakefile's
    ``RESULTS``)."""
    profile = params.base.profile
    return RESULTS if profile == "default" else RESULTS / profile


def sim_report_file(params: Params) -> Path:
    """``<results>/sim_report.md``: the expert's success per task and scene
    (``mowm sim report``; its rows beside it as ``.json``)."""
    return results_root(params) / "sim_report.md"


def report_dir(params: Params) -> Path:
    """``reports`` for the default profile, ``reports/<profile>`` otherwise."""
    profile = params.base.profile
    return REPORTS if profile == "default" else REPORTS / profile


def eval_dir(params: Params, policy: str, where: str) -> Path:
    """``<results>/eval/<policy>_<where>``: a CALVIN-protocol evaluation (``mowm eval``,
    ``mowm rollout-policy``; ``where`` a scene or ``seen``)."""
    return results_root(params) / "eval" / f"{policy}_{where}"


def agilex_eval_dir(params: Params, variant: str) -> Path:
    """``<results>/eval_agilex/mowm_<variant>``: closed-loop success on the dual-arm table
    (``mowm eval-agilex``)."""
    return results_root(params) / "eval_agilex" / f"{POLICY_PREFIX}{variant}"


def eval_tasks_dir(params: Params, policy: str) -> Path:
    """``<results>/eval_tasks/<policy>``: single-task success (``mowm eval-tasks``)."""
    return results_root(params) / "eval_tasks" / policy


__all__ = ["CHECKPOINTS", "POLICY_PREFIX", "REPORTS", "RESULTS", "SEQUENCES", "SPLITS",
           "agilex_eval_dir", "ckpt_dir", "clips_dir", "clips_split", "encoder_dir", "eval_dir",
           "eval_tasks_dir", "features_dir", "features_root", "model_dir", "pixel_viz_dir",
           "policy_dir", "report_dir", "results_root", "sim_report_file", "text_file",
           "tokens_root", "tokens_split"]
