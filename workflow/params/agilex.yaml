# The AgileX branch (paper 4.1's dual-arm platform) on the embedded dual-arm table:
#   snakemake --cores 2 all --configfile workflow/params/agilex.yaml
# With real AgileX (ACT-style HDF5) episodes, add an overlay that points data.root at their
# folder (training/ and validation/ of *.hdf5; mowm.data.agilex) and no rule generates it.
base:
  profile: agilex
data:
  format: agilex
  root: data/agilex_sim    # = agilex.root: `generate_agilex_data` makes it
clips:
  T: 3                     # 3 future frames a third of a second apart
  interval: 10             # the action chunk: T * interval = 30 steps, one second at 30 Hz
  stride: 4
  episode_end: hold        # the last 30 steps (the release, the push's end) start clips too:
                           # dropped, the policies never opened the gripper after a fold
                           # (experiments/agilex_closed_loop.py)
policy:                    # `state` reads CALVIN's scene_obs, which AgileX clips lack
  variants: [none, pixel_only, latent_only, cross_attn, concat, adaptive]
  perception: {}           # off: its auxiliary loss reads CALVIN's scene_obs, which AgileX
                           # clips lack (the recipe of reports/agilex/table3.md)
  steps: 1500              # the recipe reports/agilex/table3.md was measured with (the CALVIN
  batch_size: 256          # default moved to 6,000 x 64 after it; not measured on AgileX)
  commanded_pose: false    # CALVIN's TCP-pose offset (mowm.policy.normalize); AgileX actions
                           # are joint targets
  text: phrase             # the recipe of reports/agilex/table3.md (task: not measured here)
