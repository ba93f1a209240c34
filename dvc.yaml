# The same stages and commands as the Snakefile (tests/workflow/test_dag_parity.py keeps them
# equal), for `dvc repro`. DVC runs params.yaml as it is (the default profile); overlays such as
# the smoke profile run through Snakemake. A stage reruns when its code or a key it lists under
# `params:` changes. A training stage's resumable checkpoints (checkpoints/<stage>/<profile>, see
# mowm/paths.py) are a second, persistent output: DVC does not delete them before a rerun (the
# trainer resumes from them) and `dvc push` / `dvc pull` carry them with the models.
stages:
  generate_sim_data:
    cmd: mowm generate-sim-data --params params.yaml
    deps:
      - mowm/sim
      - mowm/data
      - mowm/encoders/text.py
    params:
      - base.seed
      - sim
      - data.root
      - data.train_scenes
      - data.val_scenes
      - data.episodes_per_scene
      - data.tasks_per_episode
      - data.val_episodes_per_scene
      - data.ann_window
    outs:
      - ${data.root}

  preprocess_clips:
    cmd: mowm preprocess --no-progress --params params.yaml
    deps:
      - ${data.root}
      - mowm/data/clips.py
      - mowm/data/preprocess.py
      - mowm/data/calvin.py
      - mowm/data/agilex.py
      - mowm/data/formats.py
      - mowm/data/idle.py
      - mowm/data/safe_npy.py
    params:
      - base.profile
      - data.root
      - data.format
      - clips
    outs:
      - ${clips.root}/${base.profile}

  embed_text:
    cmd: mowm embed-text --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - mowm/encoders/text.py
      - mowm/encoders/embed.py
    params:
      - base.profile
      - base.threads
      - clips.root
      - text
    outs:
      - ${text.root}/${base.profile}/text_embeddings.npz

  pretrain_encoder:
    cmd: mowm pretrain-encoder --no-progress --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - mowm/encoders/vjepa.py
      - mowm/encoders/jepa.py
      - mowm/encoders/probe.py
      - mowm/encoders/pretrain.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - encoder
      - tokens.grid
      - pretrain_encoder
    outs:
      - ${pretrain_encoder.out}/${base.profile}
      - checkpoints/pretrain_encoder/${base.profile}:
          persist: true

  cache_tokens:
    cmd: mowm cache-tokens --no-progress --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - ${pretrain_encoder.out}/${base.profile}
      - mowm/encoders/vjepa.py
      - mowm/encoders/cache.py
    params:
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - encoder.pretrained
      - tokens
    outs:
      - ${tokens.root}/${base.profile}

  train_latent_wm:
    cmd: mowm train-latent-wm --no-progress --params params.yaml
    deps:
      - ${tokens.root}/${base.profile}
      - ${text.root}/${base.profile}/text_embeddings.npz
      - mowm/world_models/latent.py
      - mowm/world_models/latent_data.py
      - mowm/world_models/train_latent.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - latent_wm
    outs:
      - ${latent_wm.out}/${base.profile}
      - checkpoints/train_latent_wm/${base.profile}:
          persist: true

  train_latent_decoder:
    cmd: mowm train-latent-decoder --no-progress --params params.yaml
    deps:
      - ${tokens.root}/${base.profile}
      - ${text.root}/${base.profile}/text_embeddings.npz
      - ${latent_wm.out}/${base.profile}
      - mowm/world_models/latent_decoder.py
      - mowm/world_models/train_decoder.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - latent_decoder
    outs:
      - ${latent_decoder.out}/${base.profile}
      - checkpoints/train_latent_decoder/${base.profile}:
          persist: true

  train_pixel_wm:
    cmd: mowm train-pixel-wm --no-progress --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - ${text.root}/${base.profile}/text_embeddings.npz
      - mowm/world_models/pixel.py
      - mowm/world_models/pixel_data.py
      - mowm/world_models/train_pixel.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - clips.root
      - clips.T
      - tokens.grid
      - pixel_wm
    outs:
      - ${pixel_wm.out}/${base.profile}
      - checkpoints/train_pixel_wm/${base.profile}:
          persist: true

  visualize_pixel_wm:
    cmd: mowm visualize-pixel-wm --no-progress --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - ${text.root}/${base.profile}/text_embeddings.npz
      - ${pixel_wm.out}/${base.profile}
      - mowm/world_models/pixel.py
      - mowm/world_models/pixel_data.py
      - mowm/world_models/visualize_pixel.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - pixel_wm
    outs:
      - ${pixel_wm.viz_out}/${base.profile}

  cache_features:
    cmd: mowm cache-features --no-progress --params params.yaml
    deps:
      - ${clips.root}/${base.profile}
      - ${text.root}/${base.profile}/text_embeddings.npz
      - ${pretrain_encoder.out}/${base.profile}
      - ${latent_wm.out}/${base.profile}
      - ${pixel_wm.out}/${base.profile}
      - mowm/policy/features.py
    params:
      - base.seed
      - base.profile
      - base.threads
      - base.precision
      - tokens.grid
      - features
    outs:
      - ${features.root}/${base.profile}

  train_policy:
    foreach: ${policy.variants}
    do:
      cmd: mowm train-policy --variant ${item} --no-progress --params params.yaml
      deps:
        - ${features.root}/${base.profile}
        - ${text.root}/${base.profile}/text_embeddings.npz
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
        - base.seed
        - base.profile
        - base.threads
        - base.precision
        - clips
        - policy
      outs:
        - ${policy.out}/${base.profile}/${item}
        - checkpoints/train_policy/${base.profile}/${item}:
            persist: true

  rollout_policy:
    foreach: ${policy.variants}
    do:
      cmd: mowm rollout-policy --variant ${item} --no-progress --out results/eval/mowm_${item}_${eval.scene} --params params.yaml
      deps:
        - ${policy.out}/${base.profile}/${item}
        - mowm/eval
        - mowm/sim
        - mowm/policy
      params:
        - base.seed
        - base.threads
        - base.precision
        - features.precision
        - policy.precision
        - sim
        - eval.scene
        - eval.chain_length
        - eval.workers
        - eval.threads
        - eval.batch
        - eval.video_size
        - rollout.seeds
        - rollout.num_sequences
        - rollout.ep_len
        - rollout.videos
        - policy.execute_steps
        - policy.diffusion_steps_sample
      outs:
        - results/eval/mowm_${item}_${eval.scene}:
            cache: false

  rollout_policy_seen:
    foreach: ${policy.variants}
    do:
      cmd: mowm rollout-policy --variant ${item} --split seen --no-progress --out results/eval/mowm_${item}_seen --params params.yaml
      deps:
        - ${policy.out}/${base.profile}/${item}
        - mowm/eval
        - mowm/sim
        - mowm/policy
      params:
        - base.seed
        - base.threads
        - base.precision
        - features.precision
        - policy.precision
        - sim
        - eval.chain_length
        - eval.workers
        - eval.threads
        - eval.batch
        - eval.video_size
        - rollout
        - policy.execute_steps
        - policy.diffusion_steps_sample
      outs:
        - results/eval/mowm_${item}_seen:
            cache: false

  eval_tasks:
    foreach: ${policy.variants}
    do:
      cmd: mowm eval-tasks --variant ${item} --no-progress --out results/eval_tasks/mowm_${item} --params params.yaml
      deps:
        - ${policy.out}/${base.profile}/${item}
        - mowm/eval
        - mowm/sim
        - mowm/policy
      params:
        - base.seed
        - base.threads
        - base.precision
        - features.precision
        - policy.precision
        - sim
        - eval_tasks
        - eval.sequences_seed
        - policy.execute_steps
        - policy.diffusion_steps_sample
      outs:
        - results/eval_tasks/mowm_${item}:
            cache: false

  eval_expert:
    cmd: mowm eval --policy expert --scene ${eval.scene} --out results/eval/expert_${eval.scene} --params params.yaml
    deps:
      - mowm/eval
      - mowm/sim
    params:
      - base.seed
      - sim
      - eval.scene
      - eval.ep_len
      - eval.chain_length
      - eval.num_sequences
      - eval.videos
      - eval.video_size
      - eval.sequences_seed
    outs:
      - results/eval/expert_${eval.scene}/results.jsonl
    metrics:
      - results/eval/expert_${eval.scene}/results.json:
          cache: false

  sim_report:
    cmd: mowm sim report --out results/sim_report.md --params params.yaml
    deps:
      - mowm/eval
      - mowm/sim
    params:
      - base.seed
      - sim
      - eval.ep_len
      - sim_report
    outs:
      - results/sim_report.md
      - results/sim_report.json

  render_report:  # deps list every variant of policy.variants (DVC has no foreach inside deps)
    cmd: mowm render-report --params params.yaml
    deps:
      - results/eval/mowm_concat_${eval.scene}
      - results/eval/mowm_cross_attn_${eval.scene}
      - results/eval/mowm_pixel_only_${eval.scene}
      - results/eval/mowm_latent_only_${eval.scene}
      - results/eval/mowm_none_${eval.scene}
      - results/eval/mowm_adaptive_${eval.scene}
      - results/eval/mowm_state_${eval.scene}
      - results/eval/mowm_concat_seen
      - results/eval/mowm_cross_attn_seen
      - results/eval/mowm_pixel_only_seen
      - results/eval/mowm_latent_only_seen
      - results/eval/mowm_none_seen
      - results/eval/mowm_adaptive_seen
      - results/eval/mowm_state_seen
      - results/eval_tasks/mowm_concat
      - results/eval_tasks/mowm_cross_attn
      - results/eval_tasks/mowm_pixel_only
      - results/eval_tasks/mowm_latent_only
      - results/eval_tasks/mowm_none
      - results/eval_tasks/mowm_adaptive
      - results/eval_tasks/mowm_state
      - ${policy.out}/${base.profile}/concat
      - ${policy.out}/${base.profile}/cross_attn
      - ${policy.out}/${base.profile}/pixel_only
      - ${policy.out}/${base.profile}/latent_only
      - ${policy.out}/${base.profile}/none
      - ${policy.out}/${base.profile}/adaptive
      - ${policy.out}/${base.profile}/state
      - ${pixel_wm.viz_out}/${base.profile}
      - ${latent_decoder.out}/${base.profile}
      - mowm/report
      - mowm/eval/results.py
      - mowm/tracking.py
    params:
      - base.profile
      - data.root
      - data.train_scenes
      - eval.scene
      - eval.chain_length
      - rollout
      - eval_tasks
      - tracking
      - policy.out
      - policy.variants
      - pixel_wm.viz_out
      - latent_decoder.out
    outs:
      - reports/table1.md:
          cache: false
      - reports/table2.md:
          cache: false
      - reports/index.md:
          cache: false
      - reports/figures:
          cache: false
    metrics:
      - reports/summary.json:
          cache: false

# Metrics files inside the stages' directory outputs (DVC does not allow an output inside
# another): listed here so `dvc metrics show` reads them.
metrics:
  - ${pretrain_encoder.out}/${base.profile}/probe.json
  - ${latent_wm.out}/${base.profile}/metrics.json
  - ${latent_decoder.out}/${base.profile}/metrics.json
  - ${pixel_wm.out}/${base.profile}/metrics.json
  - ${policy.out}/${base.profile}/concat/metrics.json
  - ${policy.out}/${base.profile}/cross_attn/metrics.json
  - ${policy.out}/${base.profile}/pixel_only/metrics.json
  - ${policy.out}/${base.profile}/latent_only/metrics.json
  - ${policy.out}/${base.profile}/none/metrics.json
  - ${policy.out}/${base.profile}/adaptive/metrics.json
  - ${policy.out}/${base.profile}/state/metrics.json
  - results/eval/mowm_concat_${eval.scene}/results.json
  - results/eval/mowm_cross_attn_${eval.scene}/results.json
  - results/eval/mowm_pixel_only_${eval.scene}/results.json
  - results/eval/mowm_latent_only_${eval.scene}/results.json
  - results/eval/mowm_none_${eval.scene}/results.json
  - results/eval/mowm_adaptive_${eval.scene}/results.json
  - results/eval/mowm_state_${eval.scene}/results.json
