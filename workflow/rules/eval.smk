# Evaluation on the play table: the scripted expert under the CALVIN protocol, and the expert's
# success per task and scene. Neither reads the dataset: the expert acts on the simulator state.

EVAL_CODE = sorted(glob("mowm/eval/*.py") + glob("mowm/sim/*.py"))
EXPERT_EVAL = str(layout.eval_dir(P, "expert", "{scene}"))


rule eval_expert:
    input:
        code=EVAL_CODE,
    output:
        summary=f"{EXPERT_EVAL}/results.json",
        chains=f"{EXPERT_EVAL}/results.jsonl",
    params:
        params=PARAMS,
        values=param_values("eval_expert"),
        out=lambda wc: str(layout.eval_dir(P, "expert", wc.scene)),
    log:
        f"logs/eval_expert/{PROFILE}_{{scene}}.log",
    benchmark:
        f"benchmarks/eval_expert/{PROFILE}_{{scene}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: eval_threads("eval")
    shell:
        "mowm eval --policy expert --scene {wildcards.scene}"
        " --out {params.out} {params.params} > {log} 2>&1"


rule sim_report:
    input:
        code=EVAL_CODE,
    output:
        table=str(layout.sim_report_file(P)),
        rows=str(layout.sim_report_file(P).with_suffix(".json")),
    params:
        params=PARAMS,
        values=param_values("sim_report"),
    log:
        f"logs/sim_report/{PROFILE}.log",
    benchmark:
        f"benchmarks/sim_report/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: eval_threads("eval")
    shell:
        "mowm sim report --out {output.table} {params.params} > {log} 2>&1"
