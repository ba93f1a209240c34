# The AgileX branch for DVC: `dvc repro workflow/agilex/dvc.yaml` (the embedded dual-arm table,
# workflow/params/agilex.yaml). The same stages and commands as `snakemake all --configfile
# workflow/params/agilex.yaml` (tests/workflow/test_dag_parity.py keeps them equal); every stage
# runs in the repository root (wdir) with params.yaml and the overlay, and lists the keys it
# reads in each. Paths are the agilex profile's, written out (DVC's templating reads one params
# file). A plain `dvc repro` runs the root dvc.yaml (the CALVIN branch) only. With real AgileX
# episodes, copy this file and the overlay, point data.root at them and drop
# generate_agilex_data (and eval_agilex: a user's rig has no simulator). Off by default: the
# project's .dvcignore hides this folder (else every bare `dvc status`/`push`/`pull` of the
# CALVIN branch reports these stages too); delete its line to opt in.
stages:
  generate_agilex_data:
    wdir: ../..
    cmd: mowm generate-agilex-data --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - mowm/agilex
    - mowm/data/agilex.py
    params:
    - params.yaml:
      - base.seed
      - agilex
    outs:
    - data/agilex_sim
  preprocess_clips:
    wdir: ../..
    cmd: mowm preprocess --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/agilex_sim
    - mowm/data/clips.py
    - mowm/data/preprocess.py
    - mowm/data/calvin.py
    - mowm/data/agilex.py
    - mowm/data/formats.py
    - mowm/data/idle.py
    - mowm/data/safe_npy.py
    params:
    - params.yaml:
      - base.profile
      - data.root
      - data.format
      - clips
    - workflow/params/agilex.yaml:
      - base.profile
      - data.root
      - data.format
      - clips
    outs:
    - data/clips/agilex
  embed_text:
    wdir: ../..
    cmd: mowm embed-text --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - mowm/encoders/text.py
    - mowm/encoders/embed.py
    params:
    - params.yaml:
      - base.profile
      - base.threads
      - clips.root
      - text
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - data/text/agilex/text_embeddings.npz
  pretrain_encoder:
    wdir: ../..
    cmd: mowm pretrain-encoder --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - mowm/encoders/vjepa.py
    - mowm/encoders/jepa.py
    - mowm/encoders/probe.py
    - mowm/encoders/pretrain.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - encoder
      - tokens.grid
      - pretrain_encoder
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - models/pretrain_encoder/agilex
    - checkpoints/pretrain_encoder/agilex:
        persist: true
  cache_tokens:
    wdir: ../..
    cmd: mowm cache-tokens --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - models/pretrain_encoder/agilex
    - mowm/encoders/vjepa.py
    - mowm/encoders/cache.py
    params:
    - params.yaml:
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - tokens
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - data/tokens/agilex
  train_latent_wm:
    wdir: ../..
    cmd: mowm train-latent-wm --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/tokens/agilex
    - data/text/agilex/text_embeddings.npz
    - mowm/world_models/latent.py
    - mowm/world_models/latent_data.py
    - mowm/world_models/train_latent.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - latent_wm
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - models/latent_wm/agilex
    - checkpoints/train_latent_wm/agilex:
        persist: true
  train_latent_decoder:
    wdir: ../..
    cmd: mowm train-latent-decoder --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/tokens/agilex
    - data/text/agilex/text_embeddings.npz
    - models/latent_wm/agilex
    - mowm/world_models/latent_decoder.py
    - mowm/world_models/train_decoder.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - latent_decoder
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - models/latent_decoder/agilex
    - checkpoints/train_latent_decoder/agilex:
        persist: true
  train_pixel_wm:
    wdir: ../..
    cmd: mowm train-pixel-wm --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - data/text/agilex/text_embeddings.npz
    - mowm/world_models/pixel.py
    - mowm/world_models/pixel_data.py
    - mowm/world_models/train_pixel.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - clips.T
      - tokens.grid
      - pixel_wm
    - workflow/params/agilex.yaml:
      - base.profile
      - clips.T
    outs:
    - models/pixel_wm/agilex
    - checkpoints/train_pixel_wm/agilex:
        persist: true
  visualize_pixel_wm:
    wdir: ../..
    cmd: mowm visualize-pixel-wm --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - data/text/agilex/text_embeddings.npz
    - models/pixel_wm/agilex
    - mowm/world_models/pixel.py
    - mowm/world_models/pixel_data.py
    - mowm/world_models/visualize_pixel.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - pixel_wm
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - results/visualize_pixel_wm/agilex
  cache_features:
    wdir: ../..
    cmd: mowm cache-features --no-progress --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - data/clips/agilex
    - data/text/agilex/text_embeddings.npz
    - models/pretrain_encoder/agilex
    - models/latent_wm/agilex
    - models/pixel_wm/agilex
    - mowm/policy/features.py
    params:
    - params.yaml:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - tokens.grid
      - features
    - workflow/params/agilex.yaml:
      - base.profile
    outs:
    - data/features/agilex
  train_policy:
    foreach:
    - none
    - pixel_only
    - latent_only
    - cross_attn
    - concat
    - adaptive
    do:
      wdir: ../..
      cmd: mowm train-policy --variant ${item} --no-progress --params params.yaml --params workflow/params/agilex.yaml
      deps:
      - data/features/agilex
      - data/text/agilex/text_embeddings.npz
      - mowm/policy/__init__.py
      - mowm/policy/action_space.py
      - mowm/policy/blocks.py
      - mowm/policy/cameras.py
      - mowm/policy/data.py
      - mowm/policy/denoisers.py
      - mowm/policy/features.py
      - mowm/policy/head.py
      - mowm/policy/instructions.py
      - mowm/policy/keypoints.py
      - mowm/policy/normalize.py
      - mowm/policy/perception.py
      - mowm/policy/scene_objects.py
      - mowm/policy/train.py
      - mowm/policy/fusion
      params:
      - params.yaml:
        - base.seed
        - base.profile
        - base.threads
        - base.precision
        - clips
        - policy
      - workflow/params/agilex.yaml:
        - base.profile
        - clips
        - policy
      outs:
      - models/policy/agilex/${item}
      - checkpoints/train_policy/agilex/${item}:
          persist: true
  eval_agilex:
    foreach:
    - none
    - pixel_only
    - latent_only
    - cross_attn
    - concat
    - adaptive
    do:
      wdir: ../..
      cmd: mowm eval-agilex --variant ${item} --no-progress --out results/agilex/eval_agilex/mowm_${item} --params params.yaml --params workflow/params/agilex.yaml
      deps:
      - models/policy/agilex/${item}
      - mowm/agilex
      - mowm/data/agilex.py
      - mowm/policy/planner.py
      params:
      - params.yaml:
        - base.seed
        - agilex
        - policy.execute_steps
        - policy.diffusion_steps_sample
        - clips.image_size
      outs:
      - results/agilex/eval_agilex/mowm_${item}:
          cache: false
  render_table3:
    wdir: ../..
    cmd: mowm render-report --params params.yaml --params workflow/params/agilex.yaml
    deps:
    - results/agilex/eval_agilex/mowm_none
    - results/agilex/eval_agilex/mowm_pixel_only
    - results/agilex/eval_agilex/mowm_latent_only
    - results/agilex/eval_agilex/mowm_cross_attn
    - results/agilex/eval_agilex/mowm_concat
    - results/agilex/eval_agilex/mowm_adaptive
    - models/policy/agilex/none
    - models/policy/agilex/pixel_only
    - models/policy/agilex/latent_only
    - models/policy/agilex/cross_attn
    - models/policy/agilex/concat
    - models/policy/agilex/adaptive
    - mowm/report
    - mowm/eval/results.py
    - mowm/tracking.py
    params:
    - params.yaml:
      - agilex
      - policy.variants
      - tracking
    - workflow/params/agilex.yaml:
      - policy.variants
    outs:
    - reports/agilex/table3.md:
        cache: false
    metrics:
    - reports/agilex/summary.json:
        cache: false
metrics:  # top-level metrics are relative to this file (no wdir)
- ../../models/pretrain_encoder/agilex/probe.json
- ../../models/latent_wm/agilex/metrics.json
- ../../models/latent_decoder/agilex/metrics.json
- ../../models/pixel_wm/agilex/metrics.json
- ../../models/policy/agilex/concat/metrics.json
- ../../models/policy/agilex/cross_attn/metrics.json
- ../../models/policy/agilex/pixel_only/metrics.json
- ../../models/policy/agilex/latent_only/metrics.json
- ../../models/policy/agilex/none/metrics.json
- ../../models/policy/agilex/adaptive/metrics.json
- ../../results/agilex/eval_agilex/mowm_none/results.json
- ../../results/agilex/eval_agilex/mowm_pixel_only/results.json
- ../../results/agilex/eval_agilex/mowm_latent_only/results.json
- ../../results/agilex/eval_agilex/mowm_cross_attn/results.json
- ../../results/agilex/eval_agilex/mowm_concat/results.json
- ../../results/agilex/eval_agilex/mowm_adaptive/results.json
