# The AgileX branch (paper 4.1's dual-arm platform), included when data.format is agilex
# (workflow/params/agilex.yaml: the embedded dual-arm table; point data.root at a folder of real
# AgileX episodes instead and no rule makes it). The stages between (clips, encoders, world
# models, features, policies) are the CALVIN branch's rules on the AgileX clips. Their params
# keys are workflow/agilex/dvc.yaml's lists (the same stages for DVC).

AGILEX_CODE = sorted(glob("mowm/agilex/*.py")) + ["mowm/data/agilex.py"]


if config["data"]["root"] == config["agilex"]["root"]:

    rule generate_agilex_data:
        input:
            code=AGILEX_CODE,
        output:
            directory(config["data"]["root"]),
        params:
            params=PARAMS,
            values=param_values("generate_agilex_data", AGILEX_STAGE_PARAMS),
        log:
            f"logs/generate_agilex_data/{PROFILE}.log",
        benchmark:
            f"benchmarks/generate_agilex_data/{PROFILE}.tsv"
        conda:
            "../envs/mowm.yaml"
        threads: config["agilex"]["workers"]
        shell:
            "mowm generate-agilex-data --no-progress {params.params} > {log} 2>&1"


rule eval_agilex:
    input:
        policy=f"{POLICY}/{{variant}}",
        code=AGILEX_CODE + ["mowm/policy/planner.py"],
    output:
        directory(str(layout.agilex_eval_dir(P, "{variant}"))),
    params:
        params=PARAMS,
        values=param_values("eval_agilex", AGILEX_STAGE_PARAMS),
    log:
        f"logs/eval_agilex/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/eval_agilex/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS  # the torch threads the command pins (base.threads), not 1: scheduled as 1
    # it ran beside two 1-thread trainings on 2 cores
    shell:
        "mowm eval-agilex --variant {wildcards.variant} --no-progress --out {output}"
        " {params.params} > {log} 2>&1"


rule render_table3:
    input:
        # closed-loop success only on the embedded table: a user's own task has no simulator
        evals=(
            expand(rules.eval_agilex.output[0], variant=VARIANTS)
            if config["data"]["root"] == config["agilex"]["root"]
            else []
        ),
        policies=expand(f"{POLICY}/{{variant}}", variant=VARIANTS),
        code=REPORT_CODE,
    output:
        table3=report(f"{REPORTS}/table3.md", category="Tables", labels={"table": "3"}),
        summary=f"{REPORTS}/summary.json",
    params:
        params=PARAMS,
        values=param_values("render_table3", AGILEX_STAGE_PARAMS),
    log:
        f"logs/render_table3/{PROFILE}.log",
    conda:
        "../envs/mowm.yaml"
    threads: 1
    shell:
        "mowm render-report {params.params} > {log} 2>&1"
