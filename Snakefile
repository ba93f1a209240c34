"""mowm: the paper's pipeline as one DAG. Thin: config, validation, rules/*.smk, `rule all`.

    snakemake --cores 2 all                                           # default profile
    snakemake --cores 2 all --configfile workflow/params/smoke.yaml   # smoke overlay

Rules pass paths and ``--params`` only; every parameter is read by ``mowm`` from params.yaml
and the overlays given with ``--configfile`` (handed on in the same order). The paths come from
``mowm.paths`` (the one layout module), so Snakemake runs in the environment mowm is installed
in (README command 1 makes it).
"""

import shlex
from glob import glob
from pathlib import Path

from snakemake.utils import min_version, validate

import mowm.paths as layout
from mowm.config import load_params

min_version("9.0")


configfile: "params.yaml"


report: "workflow/report/workflow.rst"


# --config first: its values are never handed on, so checking them would only mislead
if workflow.config_settings.config:
    raise ValueError(
        "--config is not handed on to the mowm commands; put the values in an overlay "
        "YAML and pass it with --configfile"
    )

validate(config, "workflow/schemas/params.schema.yaml")

# params.yaml, then every --configfile overlay in order: what each mowm command merges.
PARAMS_FILES = list(
    dict.fromkeys(
        ["params.yaml"]
        + [
            (
                str(p.relative_to(Path.cwd()))
                if p.is_relative_to(Path.cwd())
                else str(p)
            )
            for p in map(Path, workflow.overwrite_configfiles)
        ]
    )
)

# the Params every mowm command builds from the same files: the rules' paths are mowm.paths'
P = load_params(*PARAMS_FILES)
PROFILE = P.base.profile
# results of an overlay profile live apart, so a smoke run never replaces the default's
RESULTS = str(layout.results_root(P))


wildcard_constraints:
    scene="[ABCD]",


include: "workflow/rules/common.smk"
include: "workflow/rules/data.smk"
include: "workflow/rules/encoders.smk"
include: "workflow/rules/world_models.smk"
include: "workflow/rules/eval.smk"
include: "workflow/rules/policy.smk"
include: "workflow/rules/report.smk"


if config["data"]["format"] == "agilex":  # the dual-arm branch: Table 3

    include: "workflow/rules/agilex.smk"

    rule all:
        input:
            config["data"]["root"],
            CLIPS,
            LATENT_DECODER,
            PIXEL_VIZ,
            rules.render_table3.output.table3,
        default_target: True

else:

    rule all:
        input:
            config["data"]["root"],
            CLIPS,
            rules.eval_expert.output.summary.format(scene=EVAL_SCENE),
            LATENT_DECODER,
            PIXEL_VIZ,
            expand(rules.rollout_policy.output[0], variant=VARIANTS),
            rules.render_report.output.table1,
            rules.render_report.output.table2,
        default_target: True
