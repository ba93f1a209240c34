# The frame front-end on every image variant, in its cheap form (mowm.policy.perception):
# 16 spatial-softmax keypoints of a 16 / 16-wide CNN with maps at 32 x 32, the auxiliary
# object loss, perceived object tokens, read once by the head. `state` has no camera and
# trains without it. On `none` it lifts single-task success by +0.101 over no front-end (two
# seeds, 204 starts; session 26 in experiments/results/policy_recipe.md) and costs ~1.7x its
# training time; `keypoint_strides: [2, 2]` (maps at 16 x 16) is cheaper (~1.5x) but loses
# that gain (session 25). In the main job (session 27) the six image variants gain +0.146 seen
# avg len and +0.078 single-task over their models without it (both outside noise), for ~2x
# their training time: the job would take an estimated 85-100 minutes, over its budget.
policy:
  perception:
    keypoints: 16
    keypoint_channels: [16, 16]
    aux_objects: 1.0
    perceived_objects: true
    placement: once
