# Smoke profile: the whole DAG in minutes (CI).
base:
  profile: smoke
data:
  root: data/calvin_sim_smoke
  episodes_per_scene: 1
  tasks_per_episode: 3
  val_episodes_per_scene: 1
eval:
  num_sequences: 4
  videos: 1
sim_report:
  starts: 2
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
