"""Snakemake's rules and DVC's stages are one DAG: same names, commands, outputs and code deps,
for the CALVIN branch (dvc.yaml, params.yaml alone) and the AgileX branch
(workflow/agilex/dvc.yaml, params.yaml + workflow/params/agilex.yaml)."""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from workflow_helpers import ROOT, copy_workflow, run_snakemake

IGNORED_PARTS = ("__pycache__",)
AGILEX_DVC = "workflow/agilex/dvc.yaml"
AGILEX_OVERLAY = "workflow/params/agilex.yaml"


@dataclass
class Step:
    """One rule or stage: its command (split, ``--params`` pairs removed) and files."""

    name: str
    argv: list[str] = field(default_factory=list)
    params_files: list[str] = field(default_factory=list)
    outputs: set[str] = field(default_factory=set)
    code: set[str] = field(default_factory=set)
    deps: list = field(default_factory=list)  # DVC's non-params deps, before the code split


def split_command(cmd: str) -> tuple[list[str], list[str]]:
    """``(argv without --params pairs or redirections, the --params files in order)``."""
    argv, params = [], []
    tokens = shlex.split(cmd)
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if re.fullmatch(r"\d?>>?|&>|2>&1", tok):  # a redirection ends the command proper
            break
        if tok == "--params":
            params.append(tokens[i + 1])
            i += 2
            continue
        argv.append(tok)
        i += 1
    return argv, params


def _files(path: Path, root: Path = ROOT) -> set[str]:
    """``path`` itself, or every file below a directory, relative to ``root``."""
    if path.is_file():
        return {path.relative_to(root).as_posix()}
    return {p.relative_to(root).as_posix() for p in path.rglob("*")
            if p.is_file() and not any(part in IGNORED_PARTS for part in p.parts)
            and p.suffix != ".pyc"}


def snakemake_steps(*extra: str, targets: tuple[str, ...] = ("all", "sim_report")
                    ) -> dict[str, Step]:
    """The jobs of a forced dry run of every target, parsed from ``-n -p`` output."""
    proc = run_snakemake(["-n", "-p", "--forceall", "--cores", "1", *targets, *extra], cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    steps: dict[str, Step] = {}
    cur: Step | None = None
    inputs: list[str] = []
    for line in proc.stdout.splitlines():
        if m := re.fullmatch(r"(?:local)?rule (\w+):", line.strip()):
            rule = None if m.group(1) == "all" else m.group(1)
            cur = None if rule is None else steps.setdefault(rule, Step(rule))
            inputs = []
        elif cur is None:
            continue
        elif m := re.fullmatch(r"\s+wildcards: variant=(\w+)", line):
            # a job per variant: DVC's foreach stage <rule>@<variant>
            steps.pop(cur.name, None)  # the placeholder made at the rule line
            name = f"{rule}@{m.group(1)}"
            cur = steps.setdefault(name, Step(name, outputs=cur.outputs))
        elif m := re.fullmatch(r"\s+input: (.*)", line):
            inputs = m.group(1).split(", ")
        elif m := re.fullmatch(r"\s+output: (.*)", line):
            cur.outputs = set(m.group(1).split(", "))
        elif line.startswith("Shell command: "):
            cur.argv, cur.params_files = split_command(line.removeprefix("Shell command: "))
            cur.code = {f for f in inputs if f not in cur.params_files}
    made = set().union(*(s.outputs for s in steps.values())) if steps else set()
    for step in steps.values():  # what another rule makes is data, not code
        step.code -= made
    return steps


def dvc_steps(dvcfile: str = "dvc.yaml", root: Path = ROOT
              ) -> tuple[dict[str, Step], dict[str, list[str]]]:
    """The stages of ``root/dvcfile`` as DVC resolves them, and the params keys of each
    (``<params file>:<key>``)."""
    from dvc.repo import Repo

    steps: dict[str, Step] = {}
    keys: dict[str, list[str]] = {}
    with Repo(str(root)) as repo:
        for st in repo.index.stages:
            if Path(st.dvcfile.path).resolve() != (root / dvcfile).resolve():
                continue
            argv, params = split_command(st.cmd)
            # A persist out is a training stage's checkpoints folder: DVC tracks it (kept
            # across reruns, pushed and pulled), Snakemake does not declare it (its rules
            # never delete it), so it is no part of the outputs compared here.
            persist = {str(o.def_path) for o in st.outs if o.persist}
            assert all(p.startswith("checkpoints/") for p in persist), (st.name, persist)
            step = Step(st.name, argv, params,
                        {str(o.def_path) for o in st.outs if not o.persist})
            keys[st.name] = []
            step.deps = [d for d in st.deps if not hasattr(d, "params")]
            for dep in st.deps:
                if hasattr(dep, "params"):
                    where = Path(str(dep.fs_path)).resolve().relative_to(root.resolve())
                    keys[st.name] += [f"{where}:{k}" for k in dep.params or []]
            steps[st.name] = step
    made = set().union(*(s.outputs for s in steps.values()))
    for step in steps.values():  # what another stage makes is data, not code
        for dep in step.deps:
            if str(dep.def_path) not in made:
                step.code |= _files(root / str(dep.def_path), root)
    return steps, keys


@pytest.fixture(scope="module")
def both() -> tuple[dict[str, Step], dict[str, Step]]:
    return snakemake_steps(), dvc_steps()[0]


def test_same_names(both: tuple[dict[str, Step], dict[str, Step]]) -> None:
    smk, dvc = both
    assert smk, "the dry run listed no jobs"
    assert sorted(smk) == sorted(dvc)
    for name in smk:
        rule = name.split("@")[0]  # <rule>@<variant>: a job of a wildcard rule / foreach stage
        assert re.fullmatch(r"[a-z]+(_[a-z0-9]+)+", rule), f"{name}: not snake_case verb_noun"


def test_same_commands(both: tuple[dict[str, Step], dict[str, Step]]) -> None:
    smk, dvc = both
    for name, step in smk.items():
        assert step.argv == dvc[name].argv, name
        assert step.params_files == dvc[name].params_files == ["params.yaml"], name


def test_same_outputs(both: tuple[dict[str, Step], dict[str, Step]]) -> None:
    smk, dvc = both
    for name, step in smk.items():
        assert step.outputs == dvc[name].outputs, name


def test_same_code_deps(both: tuple[dict[str, Step], dict[str, Step]]) -> None:
    """Snakemake's code inputs are DVC's code deps (dirs expanded): a new file in a dep dir that
    the Snakemake globs miss fails here."""
    smk, dvc = both
    for name, step in smk.items():
        assert step.code, f"{name}: no code inputs"
        assert step.code == dvc[name].code, name


@pytest.fixture(scope="module")
def agilex_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scratch copy of the workflow where DVC sees the AgileX file: .dvcignore hides it by
    default (and test_agilex_file_is_opt_in checks that), as a user who opts in deletes its
    line."""
    import subprocess
    import sys

    root = copy_workflow(tmp_path_factory.mktemp("agilex_dvc") / "wf")
    ignore = root / ".dvcignore"
    ignore.write_text(ignore.read_text().replace(f"/{Path(AGILEX_DVC).parent}/\n", ""))
    subprocess.run([sys.executable, "-m", "dvc", "init", "--no-scm", "-q"], cwd=root, check=True)
    return root


def test_agilex_file_is_opt_in() -> None:
    """In the checkout DVC does not collect workflow/agilex/dvc.yaml (its stages would join
    every bare status, push and pull of the CALVIN branch)."""
    assert not any(name.startswith("generate_agilex") for name in dvc_steps()[0])
    assert f"/{Path(AGILEX_DVC).parent}/" in (ROOT / ".dvcignore").read_text().splitlines()


@pytest.mark.parametrize("dvcfile", ["dvc.yaml", AGILEX_DVC])
def test_dvc_params_keys_exist(dvcfile: str, agilex_root: Path) -> None:
    root = ROOT if dvcfile == "dvc.yaml" else agilex_root
    for name, keys in dvc_steps(dvcfile, root)[1].items():
        assert keys, f"{name}: lists no params"
        for entry in keys:
            where, key = entry.split(":")
            node = yaml.safe_load((root / where).read_text())
            for part in key.split("."):
                assert isinstance(node, dict) and part in node, f"{name}: params key {entry}"
                node = node[part]


@pytest.fixture(scope="module")
def agilex(agilex_root: Path) -> tuple[dict[str, Step], dict[str, Step]]:
    return (snakemake_steps("--configfile", AGILEX_OVERLAY, targets=("all",)),
            dvc_steps(AGILEX_DVC, agilex_root)[0])


def test_agilex_branch_is_one_dag(agilex: tuple[dict[str, Step], dict[str, Step]]) -> None:
    """The AgileX DVC file runs what `snakemake all --configfile agilex.yaml` runs: the same
    jobs, commands (params.yaml, then the overlay), outputs and code deps."""
    smk, dvc = agilex
    assert "generate_agilex_data" in smk and "eval_agilex@concat" in smk
    assert sorted(smk) == sorted(dvc)
    for name, step in smk.items():
        assert step.argv == dvc[name].argv, name
        assert step.params_files == dvc[name].params_files == ["params.yaml", AGILEX_OVERLAY]
        assert step.outputs == dvc[name].outputs, name
        assert step.code and step.code == dvc[name].code, name


def test_agilex_metrics_are_outputs(agilex: tuple[dict[str, Step], dict[str, Step]],
                                    agilex_root: Path) -> None:
    """The AgileX file's top-level metrics (relative to the file, not to a wdir) lie inside
    the outputs of its stages."""
    outs = set().union(*(s.outputs for s in agilex[1].values()))
    listed = yaml.safe_load((agilex_root / AGILEX_DVC).read_text())["metrics"]
    assert listed
    for m in listed:
        path = (agilex_root / AGILEX_DVC).parent.joinpath(m).resolve()
        rel = path.relative_to(agilex_root.resolve()).as_posix()
        assert any(rel.startswith(o + "/") for o in outs), m


def test_agilex_dvc_tracks_the_overlay(agilex_root: Path) -> None:
    """Each AgileX stage that reads a key the overlay sets lists it under the overlay too (a
    changed overlay value reruns it, as in Snakemake)."""
    overlay = yaml.safe_load((ROOT / AGILEX_OVERLAY).read_text())
    for name, keys in dvc_steps(AGILEX_DVC, agilex_root)[1].items():
        base = {k.split(":")[1] for k in keys if k.startswith("params.yaml:")}
        over = {k.split(":")[1] for k in keys if k.startswith(AGILEX_OVERLAY + ":")}
        for key in base:
            node = overlay
            for part in key.split("."):
                node = node.get(part) if isinstance(node, dict) else None
            assert (node is None) == (key not in over), f"{name}: {key}"


def test_overlays_are_handed_on() -> None:
    """Every --configfile reaches every mowm command, after params.yaml and in order."""
    steps = snakemake_steps("--configfile", "workflow/params/smoke.yaml")
    for name, step in steps.items():
        assert step.params_files == ["params.yaml", "workflow/params/smoke.yaml"], name


@pytest.mark.parametrize("value", ["data={root: data/elsewhere}", "policy={steps: 3.5}"])
def test_config_flag_is_refused(value: str) -> None:
    """--config values would not reach mowm: the workflow refuses them, before it checks them
    (an invalid value gets the same advice, not a schema error)."""
    proc = run_snakemake(["-n", "--cores", "1", "--config", value], cwd=ROOT)
    assert proc.returncode != 0
    assert "--config is not handed on" in proc.stdout
    assert "ValidationError" not in proc.stdout


def test_dvc_metrics_list_every_variant() -> None:
    """dvc.yaml's top-level metrics name each variant's metrics file (DVC forbids declaring a
    file inside a directory output as a stage's metric)."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for v in params["policy"]["variants"]:
        assert f"${{policy.out}}/${{base.profile}}/{v}/metrics.json" in dvc["metrics"], v
        assert f"results/eval/mowm_{v}_${{eval.scene}}/results.json" in dvc["metrics"], v
