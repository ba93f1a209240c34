# Encoders (paper 3.1): the instruction text cache, the V-JEPA 2 encoder (pre-trained here with
# the JEPA objective in the default and smoke profiles; a frozen local checkpoint in the paper
# profile) and the frozen tokens of every clip frame.

CLIPS = str(layout.clips_dir(P))
TEXT = str(layout.text_file(P))
TOKENS = str(layout.tokens_root(P))
ENCODER_MODEL = str(layout.model_dir(P.pretrain_encoder, P))
# the directory cache_tokens loads with from_pretrained
ENCODER = str(layout.encoder_dir(P))


rule embed_text:
    input:
        clips=CLIPS,
        code=["mowm/encoders/text.py", "mowm/encoders/embed.py"],
    output:
        TEXT,
    params:
        params=PARAMS,
        values=param_values("embed_text"),
    log:
        f"logs/embed_text/{PROFILE}.log",
    conda:
        "../envs/mowm.yaml"
    shell:
        "mowm embed-text {params.params} > {log} 2>&1"


if not config["encoder"]["pretrained"]:

    rule pretrain_encoder:
        input:
            clips=CLIPS,
            code=[
                "mowm/encoders/vjepa.py",
                "mowm/encoders/jepa.py",
                "mowm/encoders/probe.py",
                "mowm/encoders/pretrain.py",
            ],
        output:
            directory(ENCODER_MODEL),
        params:
            params=PARAMS,
            values=param_values("pretrain_encoder"),
            mowm=launcher,
        log:
            f"logs/pretrain_encoder/{PROFILE}.log",
        benchmark:
            f"benchmarks/pretrain_encoder/{PROFILE}.tsv"
        conda:
            "../envs/mowm.yaml"
        threads: THREADS
        shell:
            "{params.mowm} pretrain-encoder --no-progress {params.params} > {log} 2>&1"


rule cache_tokens:
    input:
        clips=CLIPS,
        encoder=ENCODER_MODEL if not config["encoder"]["pretrained"] else ENCODER,
        code=["mowm/encoders/vjepa.py", "mowm/encoders/cache.py"],
    output:
        directory(TOKENS),
    params:
        params=PARAMS,
        values=param_values("cache_tokens"),
    log:
        f"logs/cache_tokens/{PROFILE}.log",
    benchmark:
        f"benchmarks/cache_tokens/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "mowm cache-tokens --no-progress {params.params} > {log} 2>&1"
