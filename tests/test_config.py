"""Tests of mowm.config: merging overlays, validation errors that name the key and the file,
and the CLI's exit status on a bad params file."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mowm.cli import main
from mowm.config import ROOT, SCHEMA, Params, ParamsError, as_dict, load_params

PARAMS = ROOT / "params.yaml"
SMOKE = ROOT / "workflow" / "params" / "smoke.yaml"


def _yaml(tmp_path: Path, text: str, name: str = "overlay.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_default_params() -> None:
    p = load_params(PARAMS)
    assert isinstance(p, Params)
    assert p.base.profile == "default" and p.sim.image_size == 64
    assert p.data.train_scenes == ("A", "B", "C") and isinstance(p.data.train_scenes, tuple)
    assert p.data.episodes_per_scene == 20
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.sim.image_size = 128  # type: ignore[misc]


def _sections() -> dict[str, type]:
    """Params' sections: name -> dataclass."""
    params = Params()
    return {f.name: type(getattr(params, f.name)) for f in dataclasses.fields(Params)}


def test_dataclass_defaults_are_params_yaml() -> None:
    """A section built with no arguments is params.yaml's (the default profile's) section: every
    key of params.yaml and every dataclass field, so the two never say different things."""
    raw = yaml.safe_load(PARAMS.read_text())
    loaded, sections = load_params(PARAMS), _sections()
    assert sorted(raw) == sorted(sections), "params.yaml's sections are Params' fields"
    bad = []
    for name, cls in sections.items():
        default, want = cls(), getattr(loaded, name)
        names = {f.name for f in dataclasses.fields(cls)}
        bad += [f"{name}.{k}: in params.yaml, not a field of {cls.__name__}"
                for k in sorted(set(raw[name]) - names)]
        for f in dataclasses.fields(cls):
            d, v = getattr(default, f.name), getattr(want, f.name)
            if d != v or type(d) is not type(v) and not {type(d), type(v)} <= {int, float}:
                bad.append(f"{name}.{f.name}: {cls.__name__} default {d!r}, params.yaml {v!r}")
    assert not bad, "dataclass defaults disagree with params.yaml:\n" + "\n".join(bad)
    assert Params() == loaded


def test_schema_declares_exactly_the_dataclass_fields() -> None:
    """workflow/schemas/params.schema.yaml names every section and every field of its dataclass,
    and nothing else (unknown keys stay errors)."""
    schema = yaml.safe_load(SCHEMA.read_text())
    sections = _sections()
    assert schema["additionalProperties"] is False
    assert sorted(schema["properties"]) == sorted(sections)
    bad = []
    for name, cls in sections.items():
        sec = schema["properties"][name]
        declared, fields = set(sec.get("properties", {})), {f.name for f in dataclasses.fields(cls)}
        bad += [f"{name}.{k}: a field of {cls.__name__}, missing from the schema"
                for k in sorted(fields - declared)]
        bad += [f"{name}.{k}: in the schema, not a field of {cls.__name__}"
                for k in sorted(declared - fields)]
        if sec.get("additionalProperties") is not False:
            bad.append(f"{name}: the schema must set additionalProperties: false")
    assert not bad, "schema and dataclasses disagree:\n" + "\n".join(bad)


def test_schema_declares_exactly_the_perception_settings() -> None:
    """``policy.perception``, the one nested mapping the schema spells out, declares exactly
    PerceptionSettings' fields (its allowed placements too)."""
    from mowm.policy.perception import PLACEMENTS, PerceptionSettings

    sec = yaml.safe_load(SCHEMA.read_text())["properties"]["policy"]["properties"]["perception"]
    assert sec["additionalProperties"] is False
    assert set(sec["properties"]) == {f.name for f in dataclasses.fields(PerceptionSettings)}
    assert sec["properties"]["placement"]["enum"] == list(PLACEMENTS)


def test_smoke_overlay_merges() -> None:
    base, p = load_params(PARAMS), load_params(PARAMS, SMOKE)
    assert p.base.profile == "smoke"
    assert p.data.root == "data/calvin_sim_smoke"
    assert (p.data.episodes_per_scene, p.data.tasks_per_episode) == (1, 3)
    assert p.data.val_episodes_per_scene == 1
    assert p.eval.num_sequences == 4 and p.eval.videos == 1 and p.sim_report.starts == 1
    # keys the overlay does not name keep params.yaml's values (a deep merge)
    assert p.data.workers == base.data.workers == 2
    assert p.data.train_scenes == base.data.train_scenes
    assert p.eval.chain_length == base.eval.chain_length == 5 and p.sim == base.sim
    assert (p.eval.ep_len, base.eval.ep_len) == (90, 360)  # the overlay's own value wins
    assert as_dict(p)["data"]["root"] == "data/calvin_sim_smoke"


def test_later_overlay_wins(tmp_path: Path) -> None:
    a = _yaml(tmp_path, "sim: {image_size: 128}\n", "a.yaml")
    b = _yaml(tmp_path, "sim: {image_size: 200, robot_visual: box}\n", "b.yaml")
    p = load_params(PARAMS, a, b)
    assert p.sim.image_size == 200 and p.sim.robot_visual == "box"
    assert load_params(PARAMS, b, a).sim.image_size == 128


def test_an_empty_mapping_clears_and_a_partial_one_merges(tmp_path: Path) -> None:
    """``policy: {perception: {}}`` turns a front-end an earlier file set off; a mapping with
    keys changes only those."""
    on = ROOT / "workflow/params/perception.yaml"
    assert load_params(PARAMS).policy.perception == {}
    assert load_params(PARAMS, on).policy.perception["keypoints"] == 16
    off = _yaml(tmp_path, "policy: {perception: {}}\n", "off.yaml")
    assert load_params(PARAMS, on, off).policy.perception == {}
    kp = _yaml(tmp_path, "policy: {perception: {keypoints: 8}}\n", "kp.yaml")
    merged = load_params(PARAMS, on, kp).policy.perception
    assert merged["keypoints"] == 8 and merged["placement"] == "once"
    assert load_params(PARAMS, on, off, kp).policy.perception == {"keypoints": 8}


def test_the_wrist_overlay_stores_and_reads_the_same_cameras() -> None:
    p = load_params(PARAMS, ROOT / "workflow/params/agilex.yaml",
                    ROOT / "workflow/params/agilex_wrist.yaml")
    assert p.clips.cameras == p.policy.cameras == ("rgb_left_wrist", "rgb_right_wrist")
    assert load_params(PARAMS).clips.cameras == load_params(PARAMS).policy.cameras == ()


def test_unknown_key_names_key_and_file(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "sim:\n  imagesize: 128\n")
    with pytest.raises(ParamsError) as e:
        load_params(PARAMS, bad)
    assert "sim.imagesize" in str(e.value) and str(bad) in str(e.value)
    assert "unknown key" in str(e.value)


def test_unknown_section(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "simulator: {image_size: 1}\n")
    with pytest.raises(ParamsError, match="simulator"):
        load_params(PARAMS, bad)


def test_mistyped_value_names_key(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "data:\n  workers: two\n")
    with pytest.raises(ParamsError) as e:
        load_params(PARAMS, bad)
    assert "data.workers" in str(e.value) and str(bad) in str(e.value)


def test_bad_enum_names_key(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "sim: {robot_visual: shiny}\n")
    with pytest.raises(ParamsError, match=r"sim\.robot_visual"):
        load_params(PARAMS, bad)
    with pytest.raises(ParamsError, match=r"sim\.oracle"):
        load_params(PARAMS, _yaml(tmp_path, "sim: {oracle: lenient}\n", "o.yaml"))


def test_missing_file_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParamsError, match="nope.yaml"):
        load_params(PARAMS, missing)


def test_not_a_mapping(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "- just\n- a list\n")
    with pytest.raises(ParamsError, match="mapping"):
        load_params(bad)


def test_cli_reports_bad_params(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _yaml(tmp_path, "eval:\n  num_sequence: 3\n", "bad.yaml")
    rc = main(["eval", "--params", str(PARAMS), "--params", str(bad)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "eval.num_sequence" in err and "bad.yaml" in err and err.startswith("mowm: error:")


def test_cli_exit_status_subprocess(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "eval:\n  workers: -1\n", "bad.yaml")
    proc = subprocess.run([sys.executable, "-m", "mowm.cli", "eval", "--params", str(bad)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2
    assert "eval.workers" in proc.stderr and "bad.yaml" in proc.stderr
    missing = tmp_path / "absent.yaml"
    proc = subprocess.run([sys.executable, "-m", "mowm.cli", "eval", "--params", str(missing)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "absent.yaml" in proc.stderr


@pytest.mark.parametrize("text, key", [
    ("policy: {batch_size: 4.0}\n", "policy.batch_size"),
    ("rollout: {seeds: [0, 1.0]}\n", "rollout.seeds"),
    ("eval: {ep_len: 360.0}\n", "eval.ep_len"),
])
def test_integral_params_refuse_floats(tmp_path: Path, text: str, key: str) -> None:
    bad = _yaml(tmp_path, text)
    with pytest.raises(ParamsError, match="must be an integer") as e:
        load_params(PARAMS, bad)
    assert key in str(e.value) and str(bad) in str(e.value)


def test_task_text_condition_refuses_paraphrases(tmp_path: Path) -> None:
    bad = _yaml(tmp_path, "policy: {text: task, paraphrases: true}\n")
    with pytest.raises(ParamsError, match="policy.paraphrases"):
        load_params(PARAMS, bad)
    with pytest.raises(ParamsError, match=r"policy\.text"):
        load_params(PARAMS, _yaml(tmp_path, "policy: {text: words}\n", "o2.yaml"))


@pytest.mark.parametrize("section", ["eval", "eval_tasks"])
def test_evaluation_threads_are_positive_or_null(tmp_path: Path, section: str) -> None:
    with pytest.raises(ParamsError, match=rf"'{section}\.threads': 0 is less than the min"):
        load_params(PARAMS, _yaml(tmp_path, f"{section}: {{threads: 0}}\n"))
    p = load_params(PARAMS, _yaml(tmp_path, f"{section}: {{threads: null}}\n", "o2.yaml"))
    assert getattr(p, section).threads is None
