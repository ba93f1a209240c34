"""Helpers shared by the rules."""

import yaml


# The params keys each stage reads are dvc.yaml's `params:` lists, the one list for both
# engines. A job's `values` param holds their values, so Snakemake's `params` rerun trigger
# reruns exactly the jobs whose keys changed (in params.yaml or an overlay), as `dvc repro` does;
# the params files themselves are not inputs (editing one section must not rerun every stage).
STAGE_PARAMS = {
    name: stage.get("do", stage).get("params", [])
    for name, stage in yaml.safe_load(Path("dvc.yaml").read_text())["stages"].items()
}


# a rule's scheduled cores: the torch threads its command pins (base.threads, a param so that
# the numbers do not depend on --cores or the engine; null: every core of the run)
THREADS = config["base"].get("threads") or workflow.cores


def param_values(stage):
    """{key: value} of the params keys that ``stage`` reads, from the merged config."""
    values = {}
    for key in STAGE_PARAMS[stage]:
        node = config
        for part in key.split("."):
            node = node[part]
        values[key] = node
    return values
