"""``mowm render-report``: ``reports/<profile>/`` from our results and the paper's rows.

Writes ``table1.md`` (all variants, then the paper's Table 1), ``table2.md`` (the ablation:
concat, cross_attn, pixel_only, ours beside the paper's), ``index.md`` and ``figures/``; the
default profile writes to ``reports/`` itself. Every input is read and every file rendered into
a temporary folder first; only then are the files renamed into place, so a missing results file
(one error naming it, exit 1) leaves no partial report.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.paths import report_dir

TEMPLATES = Path(__file__).resolve().parent / "templates"
PAGES = ("table1.md", "table2.md", "tasks.md", "index.md")
SUMMARY = "summary.json"
FIGURES = "figures"
FILE_MODE = 0o644


def fmt_stat(stat: Any, digits: int = 3) -> str:
    """``0.940 ± 0.012`` (or ``0.940`` without a spread)."""
    text = f"{stat.mean:.{digits}f}"
    return text if stat.spread is None else f"{text} ± {stat.spread:.{digits}f}"


def environment() -> Any:
    """The Jinja2 environment of ``templates/`` (undefined names are errors)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters["stat"] = fmt_stat
    env.filters["f3"] = lambda x: f"{x:.3f}"
    env.filters["f2"] = lambda x: f"{x:.2f}"
    env.filters["sig3"] = lambda x: f"{x:.3g}"  # small errors (AgileX's 3e-4 rad^2)
    return env


def build_context(params: Params, *, tracking: bool = True) -> dict[str, Any]:
    """Everything the templates show (reads every results file; raises on a missing one)."""
    from mowm.report.collect import (
        SPLITS,
        collect_rows,
        collect_tasks,
        git_commit,
        tasks_results_dir,
        variant_results_dir,
    )
    from mowm.report.compare import RESAMPLES, differences
    from mowm.report.paper import load_paper_results
    from mowm.report.runs import display_uri, open_client, run_ref
    from mowm.tracking import tracking_uri

    rows = collect_rows(params)
    seen_rows = collect_rows(params, split="seen")
    tasks = collect_tasks(params, [r.variant for r in rows])
    diffs = {split: differences({r.variant: variant_results_dir(params, r.variant, split)
                                 for r in rows}) for split in SPLITS}
    paper = load_paper_results()
    uri = tracking_uri(params.tracking.uri)
    client = open_client(uri) if tracking else None
    runs = {r.variant: run_ref(client, uri, r.run_id) for r in rows if r.run_id}
    by_variant = {r.variant: r for r in rows}
    ablation = [(p, by_variant.get(p.variant)) for p in paper.table2]
    seeds = sorted({len(r.seeds) or 1 for r in rows})
    return {"params": params, "rows": rows, "seen_rows": seen_rows, "tasks": tasks,
            "task_names": sorted({t for v in tasks.values() for t in v["per_task"]}),
            "task_files": [str(tasks_results_dir(params, v) / "results.json") for v in tasks],
            "differences": diffs, "resamples": RESAMPLES, "paper": paper, "ablation": ablation,
            "runs": runs, "tracking_uri": display_uri(uri), "client": client,
            "commit": git_commit(ignore=(report_dir(params),)),
            "machines": machines([r.results for r in rows + seen_rows]),
            "chains": sorted({r.num_sequences for r in rows}), "seeds": seeds,
            "reference": next((p for p in paper.table1 if p.method == "MoWM"), None)}


def _row_json(row: Any) -> dict[str, Any]:
    stat = {f"sr{i + 1}": round(sr.mean, 4) for i, sr in enumerate(row.sr)}
    return {**stat, "avg_len": round(row.avg_len.mean, 4),
            "spread": None if row.avg_len.spread is None else round(row.avg_len.spread, 4),
            "spread_kind": row.spread_kind, "chains": row.num_sequences,
            "seeds": list(row.seeds)}


def machines(results: Sequence[Path]) -> list[str]:
    """The machines (``mowm.provenance.machine``) the evaluations in ``results`` ran on, one
    line each: ``cpu (cpu_capability, torch version)``; "unrecorded" for results before it."""
    out = set()
    for f in results:
        m = json.loads(Path(f).read_text()).get("machine") if Path(f).is_file() else None
        out.add(f"{m['cpu']} ({m['cpu_capability']}, torch {m['torch']})" if m else "unrecorded")
    return sorted(out)


def summary_json(ctx: Mapping[str, Any]) -> dict[str, Any]:
    """``reports/summary.json``: variant -> split -> sr1..sr5, avg_len, spread, chains, seeds
    (and ``tasks``: the single-task success), then the paired intervals per split."""
    variants: dict[str, Any] = {}
    for split, rows in (("seen", ctx["seen_rows"]), ("unseen", ctx["rows"])):
        for row in rows:
            variants.setdefault(row.variant, {})[split] = _row_json(row)
    for v, t in ctx["tasks"].items():
        variants.setdefault(v, {})["tasks"] = {
            "task_success": round(t["task_success"], 4), "starts": t["starts"],
            "per_task": {k: round(e["rate"], 4) for k, e in t["per_task"].items()}}
    return {"profile": ctx["params"].base.profile, "commit": ctx["commit"],
            "machines": ctx["machines"], "variants": variants,
            "differences": {split: [d.as_dict() for d in ds]
                            for split, ds in ctx["differences"].items()}}


def make_figures(ctx: Mapping[str, Any], dest: Path) -> list[Any]:
    """Write the figures into ``dest``; the :class:`~mowm.report.figures.Figure` list."""
    from mowm.report.figures import (
        LOSS_FIGURE,
        ROLLOUT_FIGURE,
        SUCCESS_FIGURE,
        copy_strips,
        keyframe_strip,
        plot_losses,
        plot_success,
    )
    from mowm.report.runs import loss_history

    dest.mkdir(parents=True, exist_ok=True)
    figs = [plot_success(ctx["rows"], dest / SUCCESS_FIGURE, ctx["reference"])]
    histories = {v: loss_history(ctx["client"], ref.run_id) for v, ref in ctx["runs"].items()}
    loss = plot_losses(histories, dest / LOSS_FIGURE)
    if loss is not None:
        figs.append(loss)
    rows = {r.variant: r for r in ctx["rows"]}
    row = rows.get("concat") or next(iter(rows.values()), None)  # MoWM's own fusion first
    videos = sorted(Path(row.results).parent.glob("seed_*/videos/*.mp4")) if row else []
    strip = keyframe_strip(videos[0], dest / ROLLOUT_FIGURE) if videos else None
    if strip is not None:
        figs.append(strip)
    return figs + copy_strips(ctx["params"], dest)


def _swap_in(staged: Path, out: Path) -> None:
    """Move the staged figures folder and pages into ``out`` (each by one rename)."""
    out.mkdir(parents=True, exist_ok=True)
    old = out / FIGURES
    trash = None
    if old.exists():
        trash = Path(tempfile.mkdtemp(prefix=".figures-old.", dir=out))
        os.replace(old, trash / FIGURES)
    os.replace(staged / FIGURES, old)
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)
    for page in (SUMMARY, *PAGES):  # index last: it links the rest
        os.replace(staged / page, out / page)


def render_report(params: Params, out: Path | None = None, *,
                  tracking: bool = True) -> dict[str, Any]:
    """Render the report into ``out`` (default :func:`report_dir`); returns a summary."""
    out = out if out is not None else report_dir(params)
    ctx = build_context(params, tracking=tracking)
    env = environment()
    out.parent.mkdir(parents=True, exist_ok=True)
    staged = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        figures = make_figures(ctx, staged / FIGURES)
        page_ctx = {**ctx, "figures": figures, "figures_dir": FIGURES}
        (staged / SUMMARY).write_text(json.dumps(summary_json(ctx), indent=1) + "\n",
                                      encoding="utf-8")
        os.chmod(staged / SUMMARY, FILE_MODE)
        for page in PAGES:
            text = env.get_template(f"{page}.j2").render(**page_ctx)
            (staged / page).write_text(text, encoding="utf-8")
            os.chmod(staged / page, FILE_MODE)
        _swap_in(staged, out)
    finally:
        shutil.rmtree(staged, ignore_errors=True)
    return {"out": out, "rows": ctx["rows"], "figures": figures}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``render-report`` subcommand."""
    from mowm.cli import add_params_arg

    p = subparsers.add_parser("render-report", help="reports/: Table 1, Table 2, figures")
    add_params_arg(p)
    p.add_argument("--no-tracking", action="store_true",
                   help="do not read MLflow (links without experiment, no loss curves)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, params: Params) -> int:
    """CLI entry; 0 on success. With ``data.format: agilex`` it renders Table 3
    (:mod:`mowm.report.table3`) instead of the CALVIN tables."""
    if params.data.format == "agilex":
        from mowm.report.table3 import PAGE, render_table3

        s = render_table3(params)
        print(f"render-report: {len(s['rows'])} variants -> {s['out']}/{PAGE}")
        return 0
    s = render_report(params, tracking=not args.no_tracking)
    print(f"render-report: {len(s['rows'])} variants, {len(s['figures'])} figures -> "
          f"{s['out']}/" + ", ".join(PAGES))
    return 0


__all__ = ["FIGURES", "PAGES", "build_context", "environment", "fmt_stat",
           "make_figures", "register", "render_report", "run"]
