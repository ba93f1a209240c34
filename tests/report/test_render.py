"""``mowm render-report``: pages, atomic output, the error on a missing results file."""

from __future__ import annotations

import json

import pytest

from mowm.cli import main
from mowm.config import Params
from mowm.report.collect import Stat
from mowm.report.render import fmt_stat, render_report


def test_fmt_stat() -> None:
    assert fmt_stat(Stat(0.5)) == "0.500"
    assert fmt_stat(Stat(4.1, 0.051), 2) == "4.10 ± 0.05"


def test_render(project, params: Params) -> None:  # noqa: ANN001
    root = project()
    state = root / "models" / "policy" / "default" / "concat" / "trainer_state.json"
    state.parent.mkdir(parents=True)
    state.write_text(json.dumps({"run_id": "0123456789abcdef"}))
    strip = root / "models" / "latent_decoder" / "default" / "strip.png"
    strip.parent.mkdir(parents=True)
    strip.write_bytes(b"\x89PNG fake")
    render_report(params, tracking=False)
    out = root / "reports"
    t1 = (out / "table1.md").read_text()
    seen_part, unseen_part = t1.split("## Measured here: unseen")
    order = ["`none`", "`pixel_only`", "`latent_only`", "`cross_attn`", "`concat`", "`adaptive`",
             "`state`"]
    seen_lines = [ln for ln in seen_part.splitlines() if ln.startswith("| `")]
    assert [ln.split("|")[1].strip() for ln in seen_lines] == order
    lines = [ln for ln in unseen_part.splitlines() if ln.startswith("| `")]
    assert [ln.split("|")[1].strip() for ln in lines] == order
    # seen: concat (k = 0) completed [5, 0, 1, 3]
    assert "| 0.750 | 0.500 | 0.500 | 0.250 | 0.250 | 2.25 ±" in next(
        ln for ln in seen_lines if ln.startswith("| `concat`"))
    assert "sum of the five success rates" in t1
    # concat is the 1st variant of policy.variants: chains completed [0, 5, 2, 0]
    concat = next(ln for ln in lines if ln.startswith("| `concat`"))
    assert "| 0.500 | 0.500 | 0.250 | 0.250 | 0.250 | 1.75 ± 1.18 |" in concat
    assert "[`01234567`](http://127.0.0.1:5000/#/runs/0123456789abcdef)" in concat
    assert "Reported in the paper, not measured here" in t1
    assert "| World model-based | MoWM | 0.943 | 0.873 | 0.812 | 0.750 | 0.675 | 4.10 |" in t1
    assert ("| Imitation learning-based | RT-1 | 0.533 | 0.222 | 0.094 | 0.038 | 0.013 | 0.90 |"
            in t1)
    assert "`data/calvin_sim`" in t1 and "| profile | `default` |" in t1
    assert "| machine (CPU, torch's CPU kernels) | Test CPU 9000 (AVX512, torch 2.13) (" in t1
    t2 = (out / "table2.md").read_text()
    assert ("| MoWM (only pixel feature) | `pixel_only` | reported in the paper, not measured "
            "here | 0.927 | 0.831 | 0.741 | 0.652 | 0.560 | 3.70 |") in t2
    assert t2.count("| measured here |") == 3
    assert "## Paired differences" in t2 and "| unseen | `concat` - `pixel_only` |" in t2
    tasks = (out / "tasks.md").read_text()
    row = next(ln for ln in tasks.splitlines() if ln.startswith("| open_drawer |"))
    assert row.count("1/1") + row.count("0/1") == len(params.policy.variants)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["variants"]["concat"]) == {"seen", "unseen", "tasks"}
    assert summary["variants"]["concat"]["unseen"]["avg_len"] == 1.75
    assert summary["variants"]["concat"]["unseen"]["chains"] == 4
    assert summary["variants"]["state"]["tasks"]["task_success"] == 1.0  # k = 6 >= 5 tasks
    pairs = {(d["a"], d["b"]) for d in summary["differences"]["seen"]}
    assert ("concat", "pixel_only") in pairs and ("pixel_only", "none") in pairs
    index = (out / "index.md").read_text()
    assert "(tasks.md)" in index
    assert "(figures/success_by_position.png)" in index
    assert "(figures/latent_decoder_strip.png)" in index
    assert (out / "figures" / "success_by_position.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "figures" / "latent_decoder_strip.png").read_bytes() == b"\x89PNG fake"
    assert not list(root.glob(".reports.*"))


def test_missing_results_cli(project, capsys: pytest.CaptureFixture[str]) -> None:  # noqa: ANN001
    from report_helpers import ROOT

    root = project(["concat", "none"])
    (root / "reports").mkdir()
    (root / "reports" / "table1.md").write_text("old")
    rc = main(["render-report", "--no-tracking", "--params", str(ROOT / "params.yaml")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "results/eval/mowm_pixel_only_D/results.json: missing results file" in err
    assert err.count("\n") == 1
    assert sorted(p.name for p in (root / "reports").iterdir()) == ["table1.md"]
    assert (root / "reports" / "table1.md").read_text() == "old"
    assert not list(root.glob(".reports.*"))
