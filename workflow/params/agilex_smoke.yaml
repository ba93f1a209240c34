# The AgileX branch in minutes (tests): after workflow/params/smoke.yaml and agilex.yaml.
base:
  profile: agilex_smoke
data:
  root: data/agilex_sim_smoke
agilex:
  root: data/agilex_sim_smoke
  episodes_per_task: 1
  val_episodes_per_task: 1
  image_size: 32
  eval_seeds: [0]
  eval_episodes: 1
  ep_len: 30
clips:
  T: 3
  interval: 10
  stride: 2
  image_size: 32
