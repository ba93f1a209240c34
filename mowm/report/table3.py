"""Table 3: the AgileX branch, per fusion variant (``mowm render-report`` with
``data.format: agilex``).

Per variant: the offline action error on the held-out episodes (``val/action_mse`` of
``train-policy``, over all 14 joints of the sampled 30-step chunk, and over its executed part),
what a user with real AgileX data can measure, and the closed-loop success on the dual-arm
table from ``mowm eval-agilex`` (mean over its seeds with their std, and per task). The paper
reports no AgileX numbers (its section 4 shows the real robot's roll-outs as pictures), so the
table has no paper rows; it says so. On a user's own episodes (``data.root`` other than
``agilex.root``) there is no simulator of their task, so the table has the offline error only.
Written into ``reports/<profile>/`` (``table3.md`` and
``summary.json``) through a temporary file each, after every input was read.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from mowm.config import Params
from mowm.data.safe_npy import DatasetError

PAGE = "table3.md"
SUMMARY = "summary.json"


def _read(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        raise DatasetError(path, f"is missing: run {what} first")
    return json.loads(path.read_text())


def closed_loop(params: Params) -> bool:
    """Whether the data are the embedded dual-arm table's, whose tasks ``eval-agilex`` runs."""
    return params.data.root == params.agilex.root


def collect(params: Params) -> list[dict[str, Any]]:
    """One row per ``policy.variants`` entry (``state`` is not trained on AgileX clips)."""
    from mowm.agilex.rollout import SUMMARY as EVAL_SUMMARY
    from mowm.paths import agilex_eval_dir, policy_dir
    from mowm.policy.fusion import FUSIONS
    from mowm.report.collect import LABELS, TABLE1_ORDER

    rows = []
    for v in sorted(params.policy.variants, key=lambda v: (TABLE1_ORDER + (v,)).index(v)):
        if FUSIONS.get(v).needs_scene:
            continue
        m = _read(policy_dir(params, v) / "metrics.json", f"`mowm train-policy --variant {v}`")
        row = {"variant": v, "description": LABELS.get(v, v), "action_mse": m["action_mse"],
               "action_mse_first": m["action_mse_first"], "steps": m["step"], "success": None,
               "success_std": None, "per_task": {}, "seeds": [], "episodes": 0, "machine": None}
        if closed_loop(params):
            e = _read(agilex_eval_dir(params, v) / EVAL_SUMMARY,
                      f"`mowm eval-agilex --variant {v}`")
            row.update(success=e["success"], success_std=e["success_seed_std"],
                       per_task=e["per_task"], seeds=[s["seed"] for s in e["seeds"]],
                       episodes=e["episodes"], machine=e.get("machine"))
        rows.append(row)
    return rows


def render_table3(params: Params, out: Path | None = None) -> dict[str, Any]:
    """Write ``table3.md`` and ``summary.json`` into ``out`` (default the profile's report
    folder); returns ``{"out", "rows"}``."""
    from mowm.paths import report_dir
    from mowm.report.collect import git_commit
    from mowm.report.render import environment

    out = out if out is not None else report_dir(params)
    rows = collect(params)
    ctx = {"params": params, "rows": rows, "closed_loop": closed_loop(params),
           "tasks": list(params.agilex.tasks) if closed_loop(params) else [],
           "commit": git_commit(ignore=(out,)),
           "machines": sorted({json.dumps(r["machine"]) for r in rows if r["machine"]})}
    text = environment().get_template(f"{PAGE}.j2").render(**ctx)
    summary = {"profile": params.base.profile, "commit": ctx["commit"],
               "variants": {r["variant"]: {k: r[k] for k in (
                   "action_mse", "action_mse_first", "success", "success_std", "per_task",
                   "seeds", "episodes")} for r in rows}}
    out.mkdir(parents=True, exist_ok=True)
    for name, body in ((SUMMARY, json.dumps(summary, indent=1) + "\n"), (PAGE, text)):
        tmp = out / f".{name}.tmp-{os.getpid()}"
        tmp.write_text(body, encoding="utf-8")
        os.chmod(tmp, 0o644)
        os.replace(tmp, out / name)
    return {"out": out, "rows": rows}


__all__ = ["collect", "render_table3"]
