# The frame front-end on every image variant, in its cheap form (mowm.policy.perception):
# 16 spatial-softmax keypoints of a 16 / 16-wide CNN with maps at 16 x 16, the auxiliary
# object loss, perceived object tokens, read once by the head. `state` has no camera and
# trains without it. On the default profile (README command 1 with
# `--configfile workflow/params/perception.yaml`) it lifts single-task success and costs the
# image variants ~1.5-2x their training time (experiments/results/policy_recipe.md, session 24).
policy:
  perception:
    keypoints: 16
    keypoint_channels: [16, 16]
    keypoint_strides: [2, 2]
    aux_objects: 1.0
    perceived_objects: true
    placement: once
