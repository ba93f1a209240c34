# Evaluation on the play table: the scripted expert under the CALVIN protocol, and the expert's
# success per task and scene. Neither reads the dataset: the expert acts on the simulator state.

EVAL_CODE = sorted(glob("mowm/eval/*.py") + glob("mowm/sim/*.py"))


rule eval_expert:
    input:
        code=EVAL_CODE,
        params=PARAMS_FILES,
    output:
        summary="results/eval/expert_{scene}/results.json",
        chains="results/eval/expert_{scene}/results.jsonl",
    params:
        params=PARAMS,
    log:
        "logs/eval_expert/{scene}.log",
    benchmark:
        "benchmarks/eval_expert/{scene}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: config["eval"]["workers"]
    shell:
        "mowm eval --policy expert --scene {wildcards.scene}"
        " --out results/eval/expert_{wildcards.scene} {params.params} > {log} 2>&1"


rule sim_report:
    input:
        code=EVAL_CODE,
        params=PARAMS_FILES,
    output:
        table="results/sim_report.md",
        rows="results/sim_report.json",
    params:
        params=PARAMS,
    log:
        f"logs/sim_report/{PROFILE}.log",
    benchmark:
        f"benchmarks/sim_report/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: config["eval"]["workers"]
    shell:
        "mowm sim report --out {output.table} {params.params} > {log} 2>&1"
