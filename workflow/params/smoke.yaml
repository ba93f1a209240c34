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
