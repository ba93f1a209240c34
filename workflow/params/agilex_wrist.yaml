# The AgileX policies with the two wrist cameras (mowm.policy.cameras), on top of agilex.yaml:
#   snakemake --cores 2 all --configfile workflow/params/agilex.yaml workflow/params/agilex_wrist.yaml
# The clips also store the wrist cameras' frames (frames_<key>.npy; frames.npy and the index
# are unchanged); every image variant's head reads 2 x 2 tokens of each wrist camera besides
# its fusion of the top camera's world-model features. The world models see the top camera only.
# Measured (session 28, README's AgileX section): no closed-loop gain on the embedded table,
# -0.042 [-0.135, +0.052] success over 96 paired episodes (`none` and `concat`, two training
# seeds), though the held-out action error halves; so agilex.yaml keeps the top camera only.
clips:
  cameras: [rgb_left_wrist, rgb_right_wrist]
policy:
  cameras: [rgb_left_wrist, rgb_right_wrist]
  camera_grid: 2
