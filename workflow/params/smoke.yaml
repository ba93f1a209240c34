# Smoke profile: the whole DAG in minutes (CI).
base:
  profile: smoke
data:
  root: data/calvin_sim_smoke
  episodes_per_scene: 1
  tasks_per_episode: 3
  val_episodes_per_scene: 1
eval:
  workers: 1               # in-process: spawning workers costs more than the smoke chains
  num_sequences: 4
  ep_len: 90               # short subtasks: the untrained smoke policies fail them all
  videos: 1
rollout:
  seeds: [0, 1]
  num_sequences: 2
  ep_len: 60               # short subtasks: the untrained smoke policies fail them all
  videos: 1
  seen_scenes: [A]
eval_tasks:
  scenes: [A]
  tasks: [open_drawer, turn_on_led]
  starts: 1
  ep_len: 60
  workers: 1
sim_report:
  starts: 1
  scenes: [D]
clips:
  T: 2
  interval: 4
  image_size: 32
encoder:
  hidden_size: 48
  num_hidden_layers: 2
  num_attention_heads: 2
  pred_hidden_size: 32
  pred_num_hidden_layers: 1
  pred_num_attention_heads: 2
pretrain_encoder:
  steps: 6
  batch_size: 8
  warmup: 2
  checkpoint_every: 3
  log_every: 2
  probe_frames: 40
  probe_random_seeds: 2
tokens:
  grid: 2
latent_wm:
  width: 32
  depth: 1
  heads: 2
  steps: 6
  batch_size: 4
  warmup: 2
  checkpoint_every: 3
  eval_every: 3
  eval_clips: 8
  log_every: 2
latent_decoder:
  channels: [16, 8, 8, 8]
  steps: 4
  batch_size: 4
  warmup: 1
  checkpoint_every: 2
  log_every: 2
  strip_clips: 2
policy:
  dim: 16
  fusion_heads: 2
  fusion:
    none: {frame_channels: [8, 8]}
  head_width: 16
  head_depth: 1
  head_heads: 2
  diffusion_steps_train: 10
  diffusion_steps_sample: 2
  execute_steps: 4
  eval_every: 2
  eval_clips: 4
  steps: 4
  batch_size: 4
  warmup: 1
  checkpoint_every: 2
  log_every: 2
pixel_wm:
  block_out_channels: [32, 32]
  attention: [false, true]
  num_attention_heads: [1, 1]
  cross_attention_dim: 32
  addition_time_embed_dim: 8
  feature_blocks: [0, 1]
  sample_steps: 3
  steps: 4
  batch_size: 4
  warmup: 1
  checkpoint_every: 2
  eval_every: 2
  eval_clips: 8
  log_every: 2
  strip_clips: 2
  sample_clips: 4
features:
  batch_size: 8
