"""Issue 16's repeat-values rerun on a toy workflow (cited in its note): a rule whose params
hold a whole config section reruns when a second --configfile only repeats a value, because
Snakemake starts the merged config from the overlays and so reorders the section; with the
section's keys put in params.yaml's order (workflow/rules/common.smk `_canonical`) it does not.

    python experiments/params_trigger_order.py      # prints each case's dry-run verdict
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

SNAKEFILE = '''
import yaml
configfile: "params.yaml"
ORDER = yaml.safe_load(open("params.yaml"))["sec"]
def canonical(v):
    return {k: v[k] for k in ORDER if k in v}
rule all:
    output: "out.txt"
    params: values=canonical(config["sec"]) if config["canon"] else config["sec"]
    shell: "echo {params.values} > {output}"
'''


def run(d: Path, *args: str) -> str:
    p = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "1", *args], cwd=d,
                       capture_output=True, text=True, check=True)
    return p.stdout + p.stderr


def main() -> None:
    for canon in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            (d / "Snakefile").write_text(SNAKEFILE)
            (d / "params.yaml").write_text(f"sec: {{a: 1, b: 2, c: 3}}\ncanon: {canon}\n")
            (d / "o1.yaml").write_text("sec: {c: 3}\n")  # the first overlay sets c
            (d / "o2.yaml").write_text("sec: {b: 2}\n")  # the second repeats b's value
            run(d, "--configfile", "o1.yaml")
            out = run(d, "-n", "--configfile", "o1.yaml", "o2.yaml")
            verdict = [x.strip() for x in out.splitlines()
                       if "reason: Params have changed" in x or "Nothing to be done" in x]
            print(f"keys in params.yaml's order: {canon}: {verdict[0] if verdict else out}")


if __name__ == "__main__":
    main()
