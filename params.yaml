# mowm parameters: the default profile (2 CPU cores, no downloads). One section per stage.
# Overlays (workflow/params/smoke.yaml, workflow/params/paper.yaml) are merged over this file.
base:
  seed: 0
  profile: default

sim:                       # the pybullet play table
  image_size: 64           # rgb_static is image_size x image_size
  gripper_camera: false    # also render rgb_gripper
  gripper_image_size: 64
  robot_visual: collision  # mesh | collision | box (rendering cost: see `mowm bench sim`)

data:                      # `mowm generate-sim-data`: play data in CALVIN's format
  root: data/calvin_sim
  train_scenes: [A, B, C]  # training/ split
  val_scenes: [D]          # validation/ split (the unseen scene)
  episodes_per_scene: 5
  tasks_per_episode: 16    # random feasible tasks chained per episode
  val_episodes_per_scene: 2
  workers: 2
  ann_window: 64           # max frames of a language-annotated window (CALVIN uses 64)

eval:                      # CALVIN-protocol evaluation (`mowm eval`)
  ep_len: 360              # max steps per subtask (CALVIN's EP_LEN)
  chain_length: 5
  num_sequences: 100
  scene: D
  workers: 2
  videos: 2                # mp4s of the first chains
  video_size: 128
  sequences_seed: 0

sim_report:                # `mowm sim report`: expert success per task and scene
  starts: 20
  scenes: [A, B, C, D]

clips:                     # `mowm preprocess`: clips with aligned temporal sampling (paper 3.1)
  root: data/clips         # clips of a profile go to <root>/<base.profile>/<split>/
  T: 4                     # future frames per clip
  interval: 4              # control steps between sampled frames (30 Hz control)
  stride: 8                # control steps between clip starts inside an annotated window
  image_size: 64           # frames are resized to image_size x image_size if they differ
  chunk: null              # action chunk length; null = T * interval (the same physical time)
