"""The paper overlay (workflow/params/paper.yaml): section 4.1's settings, the four local paths
a user edits, and a DAG that reads the dataset and the checkpoints instead of making them."""

from __future__ import annotations

from pathlib import Path

import yaml

from mowm.config import load_params
from tests.conftest import ROOT
from tests.workflow.workflow_helpers import run_snakemake

PAPER = ROOT / "workflow" / "params" / "paper.yaml"
#: the values a user edits: the dataset and the three pretrained checkpoints
PATHS = ("data.root", "text.path", "encoder.pretrained", "pixel_wm.pretrained")


def test_paper_overlay_holds_section_4_1() -> None:
    p = load_params(ROOT / "params.yaml", PAPER)
    assert p.base.profile == "paper"
    lw = p.latent_wm  # global batch 16, 75 epochs x 300 steps, AdamW + cosine, wd 0.04 -> 0.04
    assert (lw.batch_size, lw.steps, lw.weight_decay, lw.final_weight_decay, lw.depth) == (
        16, 75 * 300, 0.04, 0.04, 24)
    pol = p.policy  # stage 2: 7,000 steps of batch 28, AdamW lr 1e-4, weight decay 0.05
    assert (pol.steps, pol.batch_size, pol.lr, pol.weight_decay) == (7000, 28, 1e-4, 0.05)
    assert (p.eval.num_sequences, p.eval.ep_len, p.eval.scene) == (1000, 360, "D")
    assert (p.clips.image_size, p.clips.T + 1) == (256, 16)  # SVD's 256 px, 16 frames (VPP)
    assert p.text.encoder == "clip" and p.pixel_wm.latent == "vae"
    assert p.encoder.pretrained and p.pixel_wm.pretrained


def test_only_the_paths_are_marked_for_editing() -> None:
    text = PAPER.read_text()
    raw = yaml.safe_load(text)
    marked = [line.split(":")[0].strip() for line in text.splitlines() if "# EDIT" in line]
    assert marked == [k.split(".")[1] for k in PATHS]
    for key in PATHS:
        section, name = key.split(".")
        assert Path(raw[section][name]).is_absolute(), key


def test_paper_dag_reads_the_dataset_and_checkpoints(tmp_path: Path) -> None:
    """A dry run with the four paths pointed at local folders: no rule makes the dataset or the
    encoder, every variant is trained and evaluated."""
    paths = {}
    for key in PATHS:
        section, name = key.split(".")
        (tmp_path / section).mkdir()
        paths.setdefault(section, {})[name] = str(tmp_path / section)
    local = tmp_path / "local.yaml"
    local.write_text(yaml.safe_dump(paths))
    proc = run_snakemake(["-n", "--cores", "2", "all", "--configfile", str(PAPER), str(local)],
                         cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "rule generate_sim_data" not in proc.stdout
    assert "rule pretrain_encoder" not in proc.stdout
    n = len(load_params(ROOT / "params.yaml", PAPER).policy.variants)
    for rule in ("train_policy", "rollout_policy", "eval_tasks"):
        assert f"rule {rule}:" in proc.stdout
        assert any(line.split() == [rule, str(n)] for line in proc.stdout.splitlines()), rule
    assert f"{tmp_path / 'data'}" in proc.stdout  # preprocess reads the user's dataset
