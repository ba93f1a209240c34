"""The policy recipe arms of ``experiments/policy_recipe.py``: name -> the policy keys of its
overlay, flat (``policy_recipe.arm_policy`` nests a variant's and the front-end's keys). An arm's
row in a results file names it, so an arm is never changed once it has run: a new setting is a
new arm."""

from __future__ import annotations

ARMS: dict[str, str] = {
    # the recipe before (policy.batch_size 32, lr 3e-4), then larger batches, higher lr, heads
    "b32_lr3e-4_1200": "steps: 1200, batch_size: 32, lr: 0.0003, warmup: 50",
    "b32_lr3e-4_3000": "steps: 3000, batch_size: 32, lr: 0.0003, warmup: 50",
    "b256_lr3e-4_3000": "steps: 3000, batch_size: 256, lr: 0.0003, warmup: 100",
    "b256_lr1e-3_1500": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100",
    "b256_lr1e-3_3000": "steps: 3000, batch_size: 256, lr: 0.001, warmup: 100",
    "b256_lr1e-3_1500_global": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                               "head_global: true",
    "mlp512_b256_lr1e-3_3000": "steps: 3000, batch_size: 256, lr: 0.001, warmup: 100, "
                               "head: mlp, head_width: 512",
    "b128_lr1e-3_2000": "steps: 2000, batch_size: 128, lr: 0.001, warmup: 100",
    "b256_lr1e-3_6000": "steps: 6000, batch_size: 256, lr: 0.001, warmup: 100",
    "b256_lr1e-3_1500_sincos": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                               "angles: sincos",
    # session 9: EMA weights, noise on the pooled text (language generalisation)
    "b256_lr1e-3_1500_ema": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, ema: 0.995",
    "b256_lr1e-3_1500_tn0.3": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                              "text_noise: 0.3",
    "b256_lr1e-3_1500_tn0.6": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                              "text_noise: 0.6",
    "b256_lr1e-3_1500_para": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                             "paraphrases: true",
    "b256_lr1e-3_1500_para_tn0.3": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                   "paraphrases: true, text_noise: 0.3",
    # session 10: the blocks relative to the TCP, the instruction in the scene MLP
    "b256_lr1e-3_1500_rel": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                            "scene_relative: true",
    "b256_lr1e-3_1500_rel_text": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                 "scene_relative: true, scene_text: true",
    "b256_lr1e-3_1500_text": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                             "scene_text: true",
    "b256_lr1e-3_1500_drop0.1": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                "dropout: 0.1",
    "b256_lr1e-3_1500_sn0.1": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                              "state_noise: 0.1",
    "b256_lr1e-3_750": "steps: 750, batch_size: 256, lr: 0.001, warmup: 100",
    "b256_lr1e-3_1500_wd0.5": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                              "weight_decay: 0.5",
    # session 11: object tokens of the scene (mowm.policy.scene_objects)
    "b256_lr1e-3_1500_obj": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                            "scene_tokens: objects",
    "b256_lr1e-3_3000_obj": "steps: 3000, batch_size: 256, lr: 0.001, warmup: 100, "
                            "scene_tokens: objects",
    # session 11: no arm joints in the robot state (policy.robot_state: tcp)
    "b256_lr1e-3_1500_tcp": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                            "robot_state: tcp",
    "b256_lr1e-3_1500_obj_tcp": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                "scene_tokens: objects, robot_state: tcp",
    "b256_lr1e-3_1500_obj_yaw": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                "scene_tokens: objects, scene_yaw: true",
    "b256_lr1e-3_1500_obj_para": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                 "scene_tokens: objects, paraphrases: true, text_noise: 0.3",
    # session 12: the controller's commanded pose as a state input (policy.commanded_pose)
    "b256_lr1e-3_1500_cmd": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                            "commanded_pose: true",
    "b256_lr1e-3_1500_obj_cmd": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                "scene_tokens: objects, commanded_pose: true",
    "b256_lr1e-3_3000_obj_cmd": "steps: 3000, batch_size: 256, lr: 0.001, warmup: 100, "
                                "scene_tokens: objects, commanded_pose: true",
    # session 12: + the fixtures' positions in the scene (policy.scene_layout)
    "b256_lr1e-3_1500_obj_cmd_lay": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                    "scene_tokens: objects, commanded_pose: true, "
                                    "scene_layout: true",
    # session 15: the head denoises TCP poses (position control), mowm.policy.action_space
    "b256_lr1e-3_1500_pose": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                             "action_space: pose",
    # session 15: every training phrase of the clip's task at every draw, with objects + cmd
    "b256_lr1e-3_1500_obj_cmd_para": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                     "scene_tokens: objects, commanded_pose: true, "
                                     "paraphrases: true",
    # session 17: the task's condition (its training phrases' mean), mowm.policy.instructions
    "b256_lr1e-3_1500_obj_cmd_task": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                     "scene_tokens: objects, commanded_pose: true, "
                                     "text: task",
    "b256_lr1e-3_6000_obj_cmd_task": "steps: 6000, batch_size: 256, lr: 0.001, warmup: 100, "
                                     "scene_tokens: objects, commanded_pose: true, "
                                     "text: task",
    # session 18: the same samples (384k clip draws) in more, smaller steps
    "b128_lr1e-3_3000_obj_cmd_task": "steps: 3000, batch_size: 128, lr: 0.001, warmup: 100, "
                                     "scene_tokens: objects, commanded_pose: true, "
                                     "text: task",
    "b64_lr1e-3_6000_obj_cmd_task": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100, "
                                    "scene_tokens: objects, commanded_pose: true, "
                                    "text: task",
    "b64_lr1e-3_6000": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100",
    "b64_lr1e-3_6000_cmd_task": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100, "
                                "commanded_pose: true, text: task",
    # session 19: dropout in the denoiser against the image variants' overfit
    "b64_lr1e-3_6000_drop0.1": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100, "
                               "dropout: 0.1",
    "b64_lr1e-3_6000_cmd_task_drop0.1": "steps: 6000, batch_size: 64, lr: 0.001, "
                                        "warmup: 100, commanded_pose: true, text: task, "
                                        "dropout: 0.1",
    # session 20: spatial-softmax keypoint tokens of the current frame (`none`)
    "b64_lr1e-3_6000_kp32": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100, "
                            "keypoints: 32",
    "b64_lr1e-3_6000_kp32_cmd_task": "steps: 6000, batch_size: 64, lr: 0.001, warmup: 100, "
                                     "keypoints: 32, commanded_pose: true, text: task",
    "b64_lr1e-3_6000_kp32_aux1_cmd_task": "steps: 6000, batch_size: 64, lr: 0.001, "
                                          "warmup: 100, keypoints: 32, aux_objects: 1.0, "
                                          "commanded_pose: true, text: task",
    "b64_lr1e-3_6000_kp32_aux1_obj_cmd_task": "steps: 6000, batch_size: 64, lr: 0.001, "
                                              "warmup: 100, keypoints: 32, aux_objects: 1.0, "
                                              "perceived_objects: true, commanded_pose: true, "
                                              "text: task",
    # session 23: the front-end's tokens read once by the head (not at each of Phi_final's T'
    # steps), and a CNN of half the widths
    "b64_lr1e-3_6000_kp32_aux1_obj_cmd_task_once": "steps: 6000, batch_size: 64, lr: 0.001, "
                                                   "warmup: 100, keypoints: 32, aux_objects: "
                                                   "1.0, perceived_objects: true, placement: "
                                                   "once, commanded_pose: true, text: task",
    "b64_lr1e-3_6000_kp32c16_aux1_obj_cmd_task_once": "steps: 6000, batch_size: 64, "
                                                      "lr: 0.001, warmup: 100, keypoints: 32, "
                                                      "keypoint_channels: [16, 16], "
                                                      "aux_objects: 1.0, perceived_objects: "
                                                      "true, placement: once, "
                                                      "commanded_pose: true, text: task",
    # session 24: maps at 16 x 16 (keypoint_strides [2, 2]), and 16 keypoints: the default form
    "b64_lr1e-3_6000_kp32c16s22_aux1_obj_cmd_task_once": "steps: 6000, batch_size: 64, "
                                                         "lr: 0.001, warmup: 100, keypoints: "
                                                         "32, keypoint_channels: [16, 16], "
                                                         "keypoint_strides: [2, 2], "
                                                         "aux_objects: 1.0, perceived_objects: "
                                                         "true, placement: once, "
                                                         "commanded_pose: true, text: task",
    "b64_lr1e-3_6000_kp16c16s22_aux1_obj_cmd_task_once": "steps: 6000, batch_size: 64, "
                                                         "lr: 0.001, warmup: 100, keypoints: "
                                                         "16, keypoint_channels: [16, 16], "
                                                         "keypoint_strides: [2, 2], "
                                                         "aux_objects: 1.0, perceived_objects: "
                                                         "true, placement: once, "
                                                         "commanded_pose: true, text: task",
    # session 25: the maps at 16 x 16 cost the gain; 16 keypoints at 32 x 32 (strides 2, 1)
    "b64_lr1e-3_6000_kp16c16_aux1_obj_cmd_task_once": "steps: 6000, batch_size: 64, "
                                                      "lr: 0.001, warmup: 100, keypoints: 16, "
                                                      "keypoint_channels: [16, 16], "
                                                      "aux_objects: 1.0, perceived_objects: "
                                                      "true, placement: once, "
                                                      "commanded_pose: true, text: task",
    "b256_lr1e-3_1500_task": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                             "text: task",
    "b256_lr1e-3_1500_cmd_task": "steps: 1500, batch_size: 256, lr: 0.001, warmup: 100, "
                                 "commanded_pose: true, text: task",
}
