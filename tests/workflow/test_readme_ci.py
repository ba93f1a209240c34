"""The README's set-up lines and .ci/run install and test the same way."""

from __future__ import annotations

import re

from workflow_helpers import ROOT

INSTALL = ("pip install -r environment.lock", "pip install -e . --no-deps")
README_MARK = "<!-- ci:{} -->"
CI_MARK = "# ci:test-command"


def readme_command(name: str) -> list[str]:
    """The ``&&``-steps of the one-line command in the fenced block after the README's marker."""
    text = (ROOT / "README.md").read_text()
    mark = README_MARK.format(name)
    assert text.count(mark) == 1, f"README.md: marker {mark} missing or repeated"
    block = re.search(r"```\w*\n(.*?)\n```", text[text.index(mark):], re.S)
    assert block, f"README.md: no fenced block after {mark}"
    lines = block.group(1).strip().splitlines()
    assert len(lines) == 1, f"README.md {mark}: expected one line, got {lines}"
    return [step.strip() for step in lines[0].split("&&")]


def after_install(steps: list[str]) -> str:
    """What a README line runs once the install is done."""
    for step in INSTALL:
        assert step in steps, f"README.md: missing `{step}` in {steps}"
    return " && ".join(steps[steps.index(INSTALL[-1]) + 1:])


def ci_test_command() -> str:
    """The command on the line after ``# ci:test-command`` in .ci/run, its `|| rc=$?` dropped."""
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    idx = [i for i, line in enumerate(lines) if line.strip().startswith(CI_MARK)]
    assert len(idx) == 1, f".ci/run: marker {CI_MARK} missing or repeated"
    return lines[idx[0] + 1].strip().removesuffix("|| rc=$?").strip()


def test_test_command_is_the_same() -> None:
    readme = after_install(readme_command("test-command"))
    assert readme, "README.md: the test line runs nothing after the install"
    assert readme == ci_test_command()


def test_both_install_from_the_lock_file() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    for name in ("test-command", "main-command"):
        steps = readme_command(name)
        assert steps[0].startswith("python3.11 -m venv "), steps
        after_install(steps)
    for step in INSTALL:
        assert re.search(rf"^{re.escape(step)}$", ci, re.M), f".ci/run: no `{step}` line"


def test_main_command_runs_the_workflow() -> None:
    assert after_install(readme_command("main-command")).startswith("snakemake --cores 2 all")


def test_ci_script_fails_loudly() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "set -euo pipefail" in ci
    assert "snakemake --lint" in ci
    assert '"$rc" -eq 5' in ci, ".ci/run must turn pytest's exit 5 (no tests) into a failure"
