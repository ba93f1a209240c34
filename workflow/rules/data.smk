# Data: the play table's expert play data in CALVIN's format (default and smoke profiles).
# The paper profile reads real CALVIN at data.root instead and has no rule that makes it, so
# Snakemake never deletes (and re-creates) a real dataset.


if PROFILE != "paper" and config["data"]["format"] == "calvin":

    rule generate_sim_data:
        input:
            code=sorted(glob("mowm/sim/*.py") + glob("mowm/data/*.py"))
            + ["mowm/encoders/text.py"],
        output:
            directory(config["data"]["root"]),
        params:
            params=PARAMS,
            values=param_values("generate_sim_data"),
        log:
            f"logs/generate_sim_data/{PROFILE}.log",
        benchmark:
            f"benchmarks/generate_sim_data/{PROFILE}.tsv"
        conda:
            "../envs/mowm.yaml"
        threads: config["data"]["workers"]
        shell:
            "mowm generate-sim-data {params.params} > {log} 2>&1"


# Clips with aligned temporal sampling (paper 3.1): what both world models and the policy read.
rule preprocess_clips:
    input:
        data=config["data"]["root"],
        code=[
            "mowm/data/clips.py",
            "mowm/data/preprocess.py",
            "mowm/data/calvin.py",
            "mowm/data/agilex.py",
            "mowm/data/formats.py",
            "mowm/data/idle.py",
            "mowm/data/safe_npy.py",
        ],
    output:
        directory(str(layout.clips_dir(P))),
    params:
        params=PARAMS,
        values=param_values("preprocess_clips"),
    log:
        f"logs/preprocess_clips/{PROFILE}.log",
    benchmark:
        f"benchmarks/preprocess_clips/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    shell:
        "mowm preprocess --no-progress {params.params} > {log} 2>&1"
