"""The whole DAG on the smoke overlay, in a scratch copy of the workflow (CI's end-to-end run)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml
from workflow_helpers import ROOT, SMOKE, SmokeRun, run_snakemake

from mowm.data.calvin import is_complete


def _tail(path: Path, n: int = 40) -> str:
    return "\n".join(path.read_text().splitlines()[-n:]) if path.is_file() else f"({path}: none)"


def test_smoke_dag(smoke_run: SmokeRun) -> None:
    wf, proc = smoke_run.wf, smoke_run.proc
    smoke = yaml.safe_load((ROOT / SMOKE).read_text())
    profile = smoke["base"]["profile"]
    root = wf / smoke["data"]["root"]

    logs = "\n".join(f"--- {p.relative_to(wf)}\n{_tail(p)}" for p in sorted(wf.glob("logs/*/*")))
    assert proc.returncode == 0, f"{proc.stdout[-6000:]}\n{logs}"

    # the dataset: the overlay's root, complete, and the default root never made
    assert is_complete(root), f"{root} is not a complete CALVIN-format dataset"
    for split in ("training", "validation"):
        assert (root / split / "lang_annotations" / "auto_lang_ann.npy").is_file(), split
        assert sorted((root / split).glob("episode_*.npz")), split
    default_root = yaml.safe_load((ROOT / "params.yaml").read_text())["data"]["root"]
    assert not (wf / default_root).exists()

    # the evaluation: CALVIN's metrics over the overlay's number of chains
    scene = smoke.get("eval", {}).get("scene", "D")
    res = json.loads((wf / "results" / profile / "eval" / f"expert_{scene}" / "results.json")
                     .read_text())
    assert not (wf / "results" / "eval").exists()  # the default profile's results untouched
    assert res["num_sequences"] == smoke["eval"]["num_sequences"]
    assert 0.0 <= res["avg_len"] <= res["chain_length"]
    log = wf / "logs" / "eval_expert" / f"{profile}_{scene}.log"
    assert f"avg_len: {res['avg_len']:.2f}" in _tail(log)

    # the encoders and the latent world model of the overlay's profile
    assert (wf / "data" / "text" / profile / "text_embeddings.npz").is_file()
    for split in ("training", "validation"):
        assert (wf / "data" / "tokens" / profile / split / "tokens.npy").is_file(), split
    probe = json.loads((wf / "models" / "pretrain_encoder" / profile / "probe.json").read_text())
    assert {"r2"} <= set(probe["pretrained"]) and {"r2"} <= set(probe["random"])
    wm = json.loads((wf / "models" / "latent_wm" / profile / "metrics.json").read_text())
    assert wm["rollout_l1"] > 0 and wm["copy_l1"] > 0
    assert (wf / "models" / "latent_decoder" / profile / "strip.png").is_file()
    assert (wf / "mlflow.db").is_file()  # the runs went to the copy's store

    # the pixel world model, the shared features, and every variant trained and rolled out
    assert (wf / "models" / "pixel_wm" / profile / "metrics.json").is_file()
    assert list((wf / "results" / "visualize_pixel_wm" / profile).glob("*.png"))
    variants = yaml.safe_load((ROOT / "params.yaml").read_text())["policy"]["variants"]
    for v in variants:
        assert (wf / "models" / "policy" / profile / v / "model.safetensors").is_file(), v
        r = json.loads((wf / "results" / profile / "eval" / f"mowm_{v}_{scene}" /
                        "results.json").read_text())
        seeds = smoke["rollout"]["seeds"]
        assert [row["seed"] for row in r["seeds"]] == seeds, v
        assert r["num_sequences"] == smoke["rollout"]["num_sequences"] * len(seeds), v
        seen = json.loads((wf / "results" / profile / "eval" / f"mowm_{v}_seen" /
                           "results.json").read_text())
        assert seen["split"] == "seen" and seen["scene"] == ",".join(
            smoke["rollout"]["seen_scenes"]), v
        assert seen["num_sequences"] == r["num_sequences"], v
        tasks = json.loads((wf / "results" / profile / "eval_tasks" / f"mowm_{v}" /
                            "results.json").read_text())
        assert sorted(tasks["per_task"]) == sorted(smoke["eval_tasks"]["tasks"]), v
    summary = json.loads((wf / "reports" / profile / "summary.json").read_text())
    assert set(summary["variants"]) == set(variants)
    assert all({"seen", "unseen", "tasks"} <= set(e) for e in summary["variants"].values())

    # every rule that ran left its log, and the heavy ones a benchmark
    for rule, stem in (("generate_sim_data", profile), ("eval_expert", f"{profile}_{scene}"),
                       ("pretrain_encoder", profile), ("cache_tokens", profile),
                       ("train_latent_wm", profile), ("train_latent_decoder", profile),
                       ("train_pixel_wm", profile), ("cache_features", profile),
                       *((r, f"{profile}_{v}") for r in ("train_policy", "rollout_policy",
                                                         "rollout_policy_seen", "eval_tasks")
                         for v in variants)):
        assert (wf / "logs" / rule / f"{stem}.log").is_file(), rule
        assert (wf / "benchmarks" / rule / f"{stem}.tsv").is_file(), rule
    assert (wf / "logs" / "embed_text" / f"{profile}.log").is_file()

    # and the finished DAG is up to date: a second run has nothing to do
    again = run_snakemake(["-n", "--cores", "2", "all", "--configfile", SMOKE], cwd=wf)
    assert again.returncode == 0, again.stdout
    assert "Nothing to be done" in again.stdout, again.stdout[-3000:]


def _jobs(dry_run: str) -> dict[str, int]:
    """The ``Job stats`` table of a dry run: {rule: count}."""
    jobs, table = {}, False
    for line in dry_run.splitlines():
        if line.startswith("job "):
            table = True
        elif table and (m := re.fullmatch(r"(\w+)\s+(\d+)", line.strip())):
            if m.group(1) != "total":
                jobs[m.group(1)] = int(m.group(2))
        elif table and not line.strip():
            break
    return jobs


def test_a_params_change_reruns_exactly_its_readers(smoke_run: SmokeRun) -> None:
    """Editing one key of one section (here policy.lr, in the overlay) reruns the stages that
    list it and what depends on them, nothing else; the dry run leaves the DAG untouched."""
    wf = smoke_run.wf
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    overlay = wf / SMOKE
    original = overlay.read_text()
    smoke = yaml.safe_load(original)
    changed = {**smoke, "policy": {**smoke["policy"], "lr": smoke["policy"].get("lr", 1e-4) * 2}}
    try:
        overlay.write_text(yaml.safe_dump(changed, sort_keys=False))
        proc = run_snakemake(["-n", "--cores", "2", "all", "--configfile", SMOKE], cwd=wf)
    finally:
        overlay.write_text(original)
    assert proc.returncode == 0, proc.stdout[-3000:]
    n = len(yaml.safe_load((ROOT / "params.yaml").read_text())["policy"]["variants"])
    assert _jobs(proc.stdout) == {"train_policy": n, "rollout_policy": n,
                                  "rollout_policy_seen": n, "eval_tasks": n, "render_report": 1,
                                  "all": 1}, proc.stdout[-3000:]


def test_an_added_overlay_reruns_only_what_its_values_change(smoke_run: SmokeRun) -> None:
    """The overlay files are no rerun trigger (issue 16, item 9): a second overlay that sets
    policy.lr reruns the policy stages and their readers only, not the whole DAG; one that
    repeats values (a key the smoke overlay does not set, so the merged section's key order
    changes) reruns nothing."""
    wf = smoke_run.wf
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    smoke = yaml.safe_load((wf / SMOKE).read_text())
    base = yaml.safe_load((ROOT / "params.yaml").read_text())
    value = smoke["policy"].get("lr", base["policy"]["lr"])
    lr = {"policy": {"lr": value * 2}}
    same = {"policy": {"lr": value}, "base": smoke["base"]}
    n = len(base["policy"]["variants"])
    for extra, want in ((lr, {"train_policy": n, "rollout_policy": n, "rollout_policy_seen": n,
                              "eval_tasks": n, "render_report": 1, "all": 1}), (same, {})):
        path = wf / "extra_overlay.yaml"
        path.write_text(yaml.safe_dump(extra))
        try:
            proc = run_snakemake(["-n", "--cores", "2", "all", "--configfile", SMOKE,
                                  path.name], cwd=wf)
        finally:
            path.unlink()
        assert proc.returncode == 0, proc.stdout[-3000:]
        assert _jobs(proc.stdout) == want, proc.stdout[-3000:]


def test_html_report_holds_the_tables_and_figures(smoke_run: SmokeRun, tmp_path: Path) -> None:
    """``snakemake --report`` of the finished smoke run: one self-contained HTML file with the
    tables and the figures as results."""
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stdout[-4000:]
    out = tmp_path / "report.html"
    proc = run_snakemake(["--report", str(out), "--cores", "2", "--configfile", SMOKE],
                         cwd=smoke_run.wf, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:]
    html = out.read_text(errors="replace")
    for name in ("table1.md", "table2.md", "success_by_position.png", "Tables", "Figures"):
        assert name in html, name
