"""The paper's rows, as printed in its Table 1 and Table 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from mowm.report.paper import load_paper_results


def test_table1_rows() -> None:
    paper = load_paper_results()
    assert paper.split == "ABC->D"
    assert len(paper.table1) == 13
    rows = {r.method: r for r in paper.table1}
    assert rows["MoWM"].sr == (0.943, 0.873, 0.812, 0.750, 0.675)
    assert rows["MoWM"].avg_len == 4.10
    assert rows["RT-1"].sr == (0.533, 0.222, 0.094, 0.038, 0.013)
    assert rows["Pi0"].avg_len == 3.92
    assert {r.category for r in paper.table1} == {
        "Imitation learning-based", "VLA-based", "World model-based"}
    assert "Table 1" in paper.source and "Table 2" in paper.source


def test_table2_rows() -> None:
    paper = load_paper_results()
    assert [r.variant for r in paper.table2] == ["concat", "cross_attn", "pixel_only"]
    assert paper.table2[1].sr == (0.936, 0.836, 0.748, 0.665, 0.573)
    assert paper.table2[2].avg_len == 3.70


def test_bad_row(tmp_path: Path) -> None:
    bad = tmp_path / "p.yaml"
    bad.write_text("source: s\nsplit: x\ntable1: [{method: A, sr: [0.1], avg_len: 1}]\n"
                   "table2: []\n")
    with pytest.raises(ValueError, match="A: 1 success rates"):
        load_paper_results(bad)
