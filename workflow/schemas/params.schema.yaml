$schema: "https://json-schema.org/draft/2020-12/schema"
description: mowm parameters (params.yaml and its overlays). Unknown keys are errors.
type: object
additionalProperties: false
properties:
  base:
    type: object
    additionalProperties: false
    properties:
      seed: {type: integer, minimum: 0}
      profile: {type: string, enum: [default, smoke, paper, agilex, agilex_smoke]}
      threads: {type: [integer, "null"], minimum: 1}
      precision: {type: string, enum: [fp32, bf16]}
  sim:
    type: object
    additionalProperties: false
    properties:
      image_size: {type: integer, minimum: 16, maximum: 512}
      gripper_camera: {type: boolean}
      gripper_image_size: {type: integer, minimum: 16, maximum: 512}
      robot_visual: {type: string, enum: [mesh, collision, box]}
      oracle: {type: string, enum: [calvin, strict]}
  data:
    type: object
    additionalProperties: false
    properties:
      root: {type: string}
      format: {type: string, enum: [calvin, agilex]}
      train_scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
      val_scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
      episodes_per_scene: {type: integer, minimum: 1}
      tasks_per_episode: {type: integer, minimum: 1}
      val_episodes_per_scene: {type: integer, minimum: 1}
      workers: {type: integer, minimum: 1}
      ann_window: {type: integer, minimum: 8}
      action_noise: {type: number, minimum: 0}
  agilex:
    type: object
    additionalProperties: false
    properties:
      root: {type: string}
      tasks:
        type: array
        items: {type: string, enum: [fold_cloth, push_together]}
      episodes_per_task: {type: integer, minimum: 1}
      val_episodes_per_task: {type: integer, minimum: 1}
      max_tries: {type: integer, minimum: 1}
      image_size: {type: integer, minimum: 16, maximum: 512}
      robot_visual: {type: string, enum: [box, mesh]}
      control_hz: {type: integer, minimum: 1, maximum: 240}
      workers: {type: integer, minimum: 1}
      eval_seeds: {type: array, items: {type: integer, minimum: 0}, minItems: 1}
      eval_episodes: {type: integer, minimum: 1}
      ep_len: {type: integer, minimum: 1}
  eval:
    type: object
    additionalProperties: false
    properties:
      ep_len: {type: integer, minimum: 1}
      chain_length: {type: integer, minimum: 1, maximum: 11}
      num_sequences: {type: integer, minimum: 1}
      scene: {type: string, enum: [A, B, C, D]}
      workers: {type: integer, minimum: 1}
      threads: {type: [integer, "null"], minimum: 1}
      batch: {type: integer, minimum: 1}
      videos: {type: integer, minimum: 0}
      video_size: {type: integer, minimum: 16, maximum: 512}
      sequences_seed: {type: integer, minimum: 0}
  rollout:
    type: object
    additionalProperties: false
    properties:
      seeds: {type: array, items: {type: integer, minimum: 0}, minItems: 1}
      num_sequences: {type: integer, minimum: 1}
      ep_len: {type: integer, minimum: 1}
      videos: {type: integer, minimum: 0}
      seen_scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
  eval_tasks:
    type: object
    additionalProperties: false
    properties:
      scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
      tasks: {type: [array, "null"], items: {type: string}, minItems: 1}
      starts: {type: integer, minimum: 1}
      ep_len: {type: integer, minimum: 1}
      workers: {type: integer, minimum: 1}
      threads: {type: [integer, "null"], minimum: 1}
      batch: {type: integer, minimum: 1}
      phrase: {type: string, enum: [eval, train]}
  sim_report:
    type: object
    additionalProperties: false
    properties:
      starts: {type: integer, minimum: 1}
      scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
  clips:
    type: object
    additionalProperties: false
    properties:
      root: {type: string}
      T: {type: integer, minimum: 1}
      interval: {type: integer, minimum: 1}
      stride: {type: integer, minimum: 1}
      image_size: {type: integer, minimum: 16, maximum: 512}
      chunk: {type: [integer, "null"], minimum: 1}
      episode_end: {type: string, enum: [drop, hold]}
      idle: {type: string, enum: [keep, drop]}
      idle_eps: {type: number, exclusiveMinimum: 0}
      cameras: {type: array, items: {type: string}}
  tracking:
    type: object
    additionalProperties: false
    properties:
      uri: {type: [string, "null"]}
      experiment: {type: string}
  text:
    type: object
    additionalProperties: false
    properties:
      encoder: {type: string, enum: [minilm, clip]}
      path: {type: [string, "null"]}
      max_tokens: {type: integer, minimum: 1}
      root: {type: string}
  encoder:
    type: object
    additionalProperties: false
    properties:
      pretrained: {type: [string, "null"]}
      patch_size: {type: integer, minimum: 1}
      tubelet_size: {type: integer, minimum: 1}
      hidden_size: {type: integer, minimum: 8}
      num_hidden_layers: {type: integer, minimum: 1}
      num_attention_heads: {type: integer, minimum: 1}
      mlp_ratio: {type: number, exclusiveMinimum: 0}
      pred_hidden_size: {type: integer, minimum: 8}
      pred_num_hidden_layers: {type: integer, minimum: 1}
      pred_num_attention_heads: {type: integer, minimum: 1}
  pretrain_encoder:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      steps: {type: integer, minimum: 1}
      batch_size: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      final_lr: {type: number, minimum: 0}
      warmup: {type: integer, minimum: 0}
      weight_decay: {type: number, minimum: 0}
      final_weight_decay: {type: [number, "null"], minimum: 0}
      grad_clip: {type: number}
      checkpoint_every: {type: integer, minimum: 1}
      log_every: {type: integer, minimum: 1}
      num_workers: {type: integer, minimum: 0}
      out: {type: string}
      mask_ratio: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      mask_blocks: {type: integer, minimum: 1}
      ema_start: {type: number, minimum: 0, maximum: 1}
      ema_end: {type: number, minimum: 0, maximum: 1}
      probe_frames: {type: integer, minimum: 10}
      probe_ridge: {type: number, minimum: 0}
      probe_random_seeds: {type: integer, minimum: 1}
  tokens:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      root: {type: string}
      grid: {type: [integer, "null"], minimum: 1}
      batch_size: {type: integer, minimum: 1}
  latent_wm:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      steps: {type: integer, minimum: 1}
      batch_size: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      final_lr: {type: number, minimum: 0}
      warmup: {type: integer, minimum: 0}
      weight_decay: {type: number, minimum: 0}
      final_weight_decay: {type: [number, "null"], minimum: 0}
      grad_clip: {type: number}
      checkpoint_every: {type: integer, minimum: 1}
      log_every: {type: integer, minimum: 1}
      num_workers: {type: integer, minimum: 0}
      out: {type: string}
      width: {type: integer, minimum: 8}
      depth: {type: integer, minimum: 1}
      heads: {type: integer, minimum: 1}
      ffn_mult: {type: number, exclusiveMinimum: 0}
      dropout: {type: number, minimum: 0, maximum: 1}
      eval_every: {type: integer, minimum: 0}
      eval_clips: {type: integer, minimum: 1}
  latent_decoder:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      steps: {type: integer, minimum: 1}
      batch_size: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      final_lr: {type: number, minimum: 0}
      warmup: {type: integer, minimum: 0}
      weight_decay: {type: number, minimum: 0}
      final_weight_decay: {type: [number, "null"], minimum: 0}
      grad_clip: {type: number}
      checkpoint_every: {type: integer, minimum: 1}
      log_every: {type: integer, minimum: 1}
      num_workers: {type: integer, minimum: 0}
      out: {type: string}
      channels: {type: array, items: {type: integer, minimum: 1}, minItems: 1}
      strip_clips: {type: integer, minimum: 1}
  policy:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      steps: {type: integer, minimum: 1}
      batch_size: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      final_lr: {type: number, minimum: 0}
      warmup: {type: integer, minimum: 0}
      weight_decay: {type: number, minimum: 0}
      final_weight_decay: {type: [number, "null"], minimum: 0}
      grad_clip: {type: number}
      checkpoint_every: {type: integer, minimum: 1}
      log_every: {type: integer, minimum: 1}
      num_workers: {type: integer, minimum: 0}
      out: {type: string}
      variants:
        type: array
        items: {type: string, pattern: "^[a-z][a-z0-9_]*$"}
        minItems: 1
        uniqueItems: true
      dim: {type: integer, minimum: 4}
      fusion_heads: {type: integer, minimum: 1}
      fusion:  # per variant its own keys, checked by the variant (mowm.policy.fusion)
        type: object
        propertyNames: {pattern: "^[a-z][a-z0-9_]*$"}
        additionalProperties: {type: object}
      perception:  # the frame front-end (mowm.policy.perception.PerceptionSettings)
        type: object
        additionalProperties: false
        properties:
          keypoints: {type: integer, minimum: 0}
          keypoint_channels: {type: array, items: {type: integer, minimum: 1}, minItems: 1}
          keypoint_strides: {type: [array, "null"], items: {type: integer, minimum: 1}, minItems: 1}
          aux_objects: {type: number, minimum: 0}
          perceived_objects: {type: boolean}
          placement: {type: string, enum: [every_step, once]}
      cameras: {type: array, items: {type: string}}
      camera_grid: {type: integer, minimum: 1}
      head: {type: string, enum: [transformer, mlp]}
      head_width: {type: integer, minimum: 4}
      head_depth: {type: integer, minimum: 1}
      head_heads: {type: integer, minimum: 1}
      head_global: {type: boolean}
      ema: {type: number, minimum: 0, exclusiveMaximum: 1}
      text_noise: {type: number, minimum: 0}
      state_noise: {type: number, minimum: 0}
      paraphrases: {type: boolean}
      angles: {type: string, enum: [raw, sincos]}
      commanded_pose: {type: boolean}
      action_space: {type: string, enum: [relative, pose]}
      robot_state: {type: string, enum: [full, tcp]}
      instruction_snap: {type: boolean}
      text: {type: string, enum: [phrase, task]}
      ffn_mult: {type: number, exclusiveMinimum: 0}
      dropout: {type: number, minimum: 0, maximum: 1}
      diffusion_steps_train: {type: integer, minimum: 1}
      diffusion_steps_sample: {type: integer, minimum: 1}
      sampler: {type: string, enum: [ddim, ddpm]}
      prediction: {type: string, enum: [epsilon, sample]}
      beta_schedule: {type: string, enum: [linear, scaled_linear, squaredcos_cap_v2, sigmoid]}
      execute_steps: {type: integer, minimum: 1}
      eval_every: {type: integer, minimum: 0}
      eval_clips: {type: integer, minimum: 1}
      threads: {type: [integer, "null"], minimum: 1}
  pixel_wm:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      steps: {type: integer, minimum: 1}
      batch_size: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      final_lr: {type: number, minimum: 0}
      warmup: {type: integer, minimum: 0}
      weight_decay: {type: number, minimum: 0}
      final_weight_decay: {type: [number, "null"], minimum: 0}
      grad_clip: {type: number}
      checkpoint_every: {type: integer, minimum: 1}
      log_every: {type: integer, minimum: 1}
      num_workers: {type: integer, minimum: 0}
      out: {type: string}
      pretrained: {type: [string, "null"]}
      latent: {type: string, enum: [s2d, pixel, vae]}
      latent_factor: {type: integer, minimum: 1}
      scaling_factor: {type: number, exclusiveMinimum: 0}
      residual: {type: boolean}
      block_out_channels: {type: array, items: {type: integer, minimum: 32, multipleOf: 32}, minItems: 1}
      attention: {type: array, items: {type: boolean}, minItems: 1}
      num_attention_heads: {type: array, items: {type: integer, minimum: 1}, minItems: 1}
      layers_per_block: {type: integer, minimum: 1}
      cross_attention_dim: {type: integer, minimum: 1}
      addition_time_embed_dim: {type: integer, minimum: 2, multipleOf: 2}
      fps: {type: integer, minimum: 1}
      motion_bucket_id: {type: integer, minimum: 0}
      noise_aug_strength: {type: number, minimum: 0}
      p_mean: {type: number}
      p_std: {type: number, exclusiveMinimum: 0}
      cond_aug_mean: {type: number}
      cond_aug_std: {type: number, minimum: 0}
      sigma_min: {type: number, exclusiveMinimum: 0}
      sigma_max: {type: number, exclusiveMinimum: 0}
      sample_steps: {type: integer, minimum: 1}
      feature_sigma: {type: number, exclusiveMinimum: 0}
      feature_blocks: {type: array, items: {type: integer, minimum: 0}, minItems: 1, uniqueItems: true}
      eval_every: {type: integer, minimum: 0}
      eval_clips: {type: integer, minimum: 1}
      strip_clips: {type: integer, minimum: 1}
      sample_clips: {type: integer, minimum: 1}
      viz_out: {type: string}
  features:
    type: object
    additionalProperties: false
    properties:
      precision: {type: ["null", string], enum: [null, fp32, bf16]}
      root: {type: string}
      batch_size: {type: integer, minimum: 1}
