# Stage 2 (paper 3.2): the frozen world models' features of every clip, computed once and
# shared by every variant; one policy per fusion variant; its CALVIN-protocol rollouts.

FEATURES = str(layout.features_root(P))
POLICY = str(layout.model_dir(P.policy, P))
VARIANTS = config["policy"]["variants"]
POLICY_CODE = sorted(glob("mowm/policy/*.py") + glob("mowm/policy/fusion/*.py"))
# what training runs: the planner is rollout-time code (a change to it reruns only rollouts)
TRAIN_POLICY_CODE = [f for f in POLICY_CODE if f != "mowm/policy/planner.py"]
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
    output:
        directory(FEATURES),
    params:
        params=PARAMS,
        values=param_values("cache_features"),
    log:
        f"logs/cache_features/{PROFILE}.log",
    benchmark:
        f"benchmarks/cache_features/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "mowm cache-features --no-progress {params.params} > {log} 2>&1"


rule train_policy:
    input:
        features=FEATURES,
        text=TEXT,
        code=TRAIN_POLICY_CODE,
    output:
        directory(f"{POLICY}/{{variant}}"),
    params:
        params=PARAMS,
        values=param_values("train_policy"),
        mowm=launcher,
    log:
        f"logs/train_policy/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/train_policy/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: config["policy"].get("threads") or THREADS
    # every training before any evaluation, in policy.variants' order (the default lists
    # `state`, the shortest, last): the evaluations of finished variants fill the cores
    priority: lambda wc: 1 + VARIANTS[::-1].index(wc.variant)
    shell:
        "{params.mowm} train-policy --variant {wildcards.variant} --no-progress {params.params}"
        " > {log} 2>&1"


rule rollout_policy:
    input:
        policy=f"{POLICY}/{{variant}}",
        code=EVAL_CODE + POLICY_CODE,
    output:
        directory(str(layout.eval_dir(P, "mowm_{variant}", EVAL_SCENE))),
    params:
        params=PARAMS,
        values=param_values("rollout_policy"),
    log:
        f"logs/rollout_policy/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/rollout_policy/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: eval_threads("eval")
    shell:
        "mowm rollout-policy --variant {wildcards.variant} --no-progress --out {output}"
        " {params.params} > {log} 2>&1"


rule rollout_policy_seen:
    input:
        policy=f"{POLICY}/{{variant}}",
        code=EVAL_CODE + POLICY_CODE,
    output:
        directory(str(layout.eval_dir(P, "mowm_{variant}", "seen"))),
    params:
        params=PARAMS,
        values=param_values("rollout_policy_seen"),
    log:
        f"logs/rollout_policy_seen/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/rollout_policy_seen/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: eval_threads("eval")
    shell:
        "mowm rollout-policy --variant {wildcards.variant} --split seen --no-progress"
        " --out {output} {params.params} > {log} 2>&1"


rule eval_tasks:
    input:
        policy=f"{POLICY}/{{variant}}",
        code=EVAL_CODE + POLICY_CODE,
    output:
        directory(str(layout.eval_tasks_dir(P, "mowm_{variant}"))),
    params:
        params=PARAMS,
        values=param_values("eval_tasks"),
    log:
        f"logs/eval_tasks/{PROFILE}_{{variant}}.log",
    benchmark:
        f"benchmarks/eval_tasks/{PROFILE}_{{variant}}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: eval_threads("eval_tasks")
    shell:
        "mowm eval-tasks --variant {wildcards.variant} --no-progress --out {output}"
        " {params.params} > {log} 2>&1"
