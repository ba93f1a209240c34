# World models (paper 3.1): the latent world model F (eq. 2) on the cached V-JEPA 2 tokens, and
# its visualisation decoder (paper 4.3).

LATENT_WM = str(layout.model_dir(P.latent_wm, P))
LATENT_DECODER = str(layout.model_dir(P.latent_decoder, P))


rule train_latent_wm:
    input:
        tokens=TOKENS,
        text=TEXT,
        code=[
            "mowm/world_models/latent.py",
            "mowm/world_models/latent_data.py",
            "mowm/world_models/train_latent.py",
        ],
    output:
        directory(LATENT_WM),
    params:
        params=PARAMS,
        values=param_values("train_latent_wm"),
        mowm=launcher,
    log:
        f"logs/train_latent_wm/{PROFILE}.log",
    benchmark:
        f"benchmarks/train_latent_wm/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "{params.mowm} train-latent-wm --no-progress {params.params} > {log} 2>&1"


rule train_latent_decoder:
    input:
        tokens=TOKENS,
        text=TEXT,
        latent_wm=LATENT_WM,
        code=[
            "mowm/world_models/latent_decoder.py",
            "mowm/world_models/train_decoder.py",
        ],
    output:
        directory(LATENT_DECODER),
    params:
        params=PARAMS,
        values=param_values("train_latent_decoder"),
        mowm=launcher,
    log:
        f"logs/train_latent_decoder/{PROFILE}.log",
    benchmark:
        f"benchmarks/train_latent_decoder/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "{params.mowm} train-latent-decoder --no-progress {params.params} > {log} 2>&1"


# The pixel world model G (eq. 1; SVD's UNet with text cross-attention) and its inspection.
PIXEL_WM = str(layout.model_dir(P.pixel_wm, P))
PIXEL_VIZ = str(layout.pixel_viz_dir(P))
PIXEL_CODE = ["mowm/world_models/pixel.py", "mowm/world_models/pixel_data.py"]


rule train_pixel_wm:
    input:
        clips=CLIPS,
        text=TEXT,
        code=PIXEL_CODE + ["mowm/world_models/train_pixel.py"],
    output:
        directory(PIXEL_WM),
    params:
        params=PARAMS,
        values=param_values("train_pixel_wm"),
        mowm=launcher,
    log:
        f"logs/train_pixel_wm/{PROFILE}.log",
    benchmark:
        f"benchmarks/train_pixel_wm/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "{params.mowm} train-pixel-wm --no-progress {params.params} > {log} 2>&1"


rule visualize_pixel_wm:
    input:
        clips=CLIPS,
        text=TEXT,
        pixel_wm=PIXEL_WM,
        code=PIXEL_CODE + ["mowm/world_models/visualize_pixel.py"],
    output:
        directory(PIXEL_VIZ),
    params:
        params=PARAMS,
        values=param_values("visualize_pixel_wm"),
    log:
        f"logs/visualize_pixel_wm/{PROFILE}.log",
    benchmark:
        f"benchmarks/visualize_pixel_wm/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: THREADS
    shell:
        "mowm visualize-pixel-wm --no-progress {params.params} > {log} 2>&1"
