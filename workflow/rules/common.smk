"""Helpers shared by the rules."""

import yaml


# The params keys each stage reads are dvc.yaml's `params:` lists, the one list for both
# engines. A job's `values` param holds their values, so Snakemake's `params` rerun trigger
# reruns exactly the jobs whose keys changed (in params.yaml or an overlay), as `dvc repro` does;
# the params files themselves are not inputs (editing one section must not rerun every stage).
def _stage_params(dvcfile):
    """{stage: [keys]} of a dvc.yaml; a ``{file: [keys]}`` entry (the AgileX file lists keys
    per params file) adds its keys, each once."""
    out = {}
    for name, stage in yaml.safe_load(Path(dvcfile).read_text())["stages"].items():
        keys = []
        for entry in stage.get("do", stage).get("params", []):
            listed = [entry] if isinstance(entry, str) else [k for v in entry.values() for k in v]
            for key in listed:
                if key not in keys:
                    keys.append(key)
        out[name] = keys
    return out


class ParamsArgs:
    """The ``--params`` arguments every rule's command gets (``{params.params}``). Not a str on
    purpose: Snakemake's params rerun trigger leaves out values it cannot serialise, so which
    files hold the values is no trigger; what reruns a job is its ``values`` param (the keys
    its stage reads). Adding an overlay file reruns only the jobs whose values it changes."""

    def __init__(self, files):
        self.text = " ".join(f"--params {shlex.quote(p)}" for p in files)

    def __str__(self):
        return self.text


PARAMS = ParamsArgs(PARAMS_FILES)  # params.yaml, then every overlay (the Snakefile's list)


class Launcher:
    """A training rule's command prefix (``{params.mowm}``): ``mowm``, or ``torchrun
    --standalone --nproc_per_node N -m mowm.cli`` when the job's resources ask for N > 1 GPUs
    (``gpu``, the SLURM executor's resource; e.g. ``--set-resources train_policy:gpu=4``).
    Every training stage runs under torchrun as it is (rank 0 writes; batch_size is per
    process). Not a str, so no params rerun trigger: the GPU count of a finished job is a
    resource, not a value (README, "Real CALVIN")."""

    def __init__(self, gpus):
        n = int(gpus or 0)
        self.text = (f"torchrun --standalone --nproc_per_node {n} -m mowm.cli" if n > 1
                     else "mowm")

    def __str__(self):
        return self.text


def launcher(wildcards, resources):
    """:class:`Launcher` of a job from its resources."""
    return Launcher(getattr(resources, "gpu", 0))
STAGE_PARAMS = _stage_params("dvc.yaml")
AGILEX_STAGE_PARAMS = _stage_params("workflow/agilex/dvc.yaml")  # the AgileX-only stages


# a rule's scheduled cores: the torch threads its command pins (base.threads, a param so that
# the numbers do not depend on --cores or the engine; null: every core of the run)
THREADS = config["base"].get("threads") or workflow.cores


def eval_threads(section):
    """An evaluation's scheduled cores (section eval or eval_tasks): the torch threads its
    command pins (``threads``; null: THREADS), or its worker processes where they are more
    (each takes at least one thread; mowm.cli.command_threads)."""
    return max(config[section].get("threads") or THREADS, config[section]["workers"])


def _canonical(value, template):
    """``value`` with every mapping's keys in params.yaml's order (``template``; keys it lacks
    after them, sorted). Snakemake's params trigger compares reprs, and the merged config's key
    order depends on the overlays (Snakemake starts the config from the --configfile values,
    then adds params.yaml's other keys): an overlay that only repeats a value would otherwise
    reorder its section and rerun the section's readers. Without overlays the order is
    params.yaml's already, so runs recorded before keep their values."""
    if isinstance(value, dict):
        template = template if isinstance(template, dict) else {}
        keys = [k for k in template if k in value] + sorted(k for k in value if k not in template)
        return {k: _canonical(value[k], template.get(k)) for k in keys}
    return value


_PARAMS_ORDER = yaml.safe_load(Path("params.yaml").read_text())


def param_values(stage, table=STAGE_PARAMS):
    """{key: value} of the params keys that ``stage`` reads (in ``table``), from the merged
    config, in an order no overlay changes."""
    values = {}
    for key in table[stage]:
        node, template = config, _PARAMS_ORDER
        for part in key.split("."):
            node = node[part]
            template = template.get(part) if isinstance(template, dict) else None
        values[key] = _canonical(node, template)
    return values
