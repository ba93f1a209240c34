"""Tests for mowm.encoders.embed: the text cache covers every instruction a stage meets."""

from __future__ import annotations

from pathlib import Path

from mowm.config import load_params
from mowm.encoders.embed import instructions
from mowm.sim.language import EVAL_ANNOTATIONS

ROOT = Path(__file__).resolve().parents[2]


def test_instructions_cover_clips_and_evaluation(tmp_path) -> None:
    import json

    for split, anns in (("training", ["open the drawer", "lift it"]),
                        ("validation", ["lift it", "go left"])):
        d = tmp_path / "clips" / "smoke" / split
        d.mkdir(parents=True)
        import numpy as np

        np.savez(d / "index.npz", lang_index=np.zeros(1, dtype=np.int64))
        (d / "meta.json").write_text(json.dumps({"format": "mowm-clips/1",
                                                 "lang": {"ann": anns, "task": anns}}))
    overlay = tmp_path / "o.yaml"
    overlay.write_text(f"base: {{profile: smoke}}\nclips: {{root: {tmp_path / 'clips'}}}\n")
    params = load_params(ROOT / "params.yaml", overlay)
    got = instructions(params)
    assert got[:3] == ["open the drawer", "lift it", "go left"]
    assert set(EVAL_ANNOTATIONS.values()) <= set(got)
    assert len(got) == len(set(got))
