# Stage 2 (paper 3.2): the frozen world models' features of every clip, computed once and
# shared by every variant; one policy per fusion variant; its CALVIN-protocol rollouts.

FEATURES = f"{config['features']['root']}/{PROFILE}"
POLICY = f"{config['policy']['out']}/{PROFILE}"
VARIANTS = config["policy"]["variants"]
POLICY_CODE = sorted(glob("mowm/policy/*.py") + glob("mowm/policy/fusion/*.py"))
EVAL_SCENE = config["eval"]["scene"]


wildcard_constraints:
    variant="|".join(VARIANTS),


rule cache_features:
    input:
        clips=CLIPS,
        text=TEXT,
        encoder=ENCODER_MODEL if not config["encoder"]["pretrained"] else ENCODER,
        latent_wm=LATENT_WM,
        pixel_wm=PIXEL_WM,
        code=["mowm/policy/features.py"],
        params=PARAMS_FILES,
    output:
        directory(FEATURES),
    params:
        params=PARAMS,
    log:
        f"logs/cache_features/{PROFILE}.log",
    benchmark:
        f"benchmarks/cache_features/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: workflow.cores
    shell:
        "mowm cache-features --no-progress {params.params} > {log} 2>&1"


rule train_policy:
    input:
        features=FEATURES,
        text=TEXT,
        code=POLICY_CODE,
        params=PARAMS_FILES,
    output:
        directory(f"{POLICY}/{{variant}}"),
    params:
        params=PARAMS,
    log:
        f"logs/train_policy/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/train_policy/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: 1
    shell:
        "mowm train-policy --variant {wildcards.variant} --no-progress {params.params}"
        " > {log} 2>&1"


rule rollout_policy:
    input:
        policy=f"{POLICY}/{{variant}}",
        code=EVAL_CODE + POLICY_CODE,
        params=PARAMS_FILES,
    output:
        summary=f"{RESULTS}/eval/mowm_{{variant}}_{EVAL_SCENE}/results.json",
        chains=f"{RESULTS}/eval/mowm_{{variant}}_{EVAL_SCENE}/results.jsonl",
    params:
        params=PARAMS,
        scene=EVAL_SCENE,
        out=lambda wc: f"{RESULTS}/eval/mowm_{wc.variant}_{EVAL_SCENE}",
    log:
        f"logs/rollout_policy/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/rollout_policy/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: config["eval"]["workers"]
    shell:
        "mowm eval --policy mowm_{wildcards.variant} --scene {params.scene}"
        " --no-progress --out {params.out} {params.params} > {log} 2>&1"
