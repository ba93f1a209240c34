# The paper's reported CALVIN ABC->D numbers, copied as printed (three decimals for the success
# rates, two for the average length). Nothing here is measured by this project.
source: >-
  "MoWM: Mixture-of-World-Models for Embodied Planning via Latent-to-Pixel Feature
  Modulation", Table 1 "Comparison of various embodied action planning methods on the CALVIN
  dataset" (tab:calvin_results) and Table 2 "Ablation study of the latent and pixel feature
  fusion approaches in MoWM on the CALVIN dataset" (tab:ablation); CALVIN ABC->D split (train
  on scenes A, B, C; test on the unseen scene D), 5-task chains.
split: ABC->D
table1:
  - {category: Imitation learning-based, method: RT-1, sr: [0.533, 0.222, 0.094, 0.038, 0.013], avg_len: 0.90}
  - {category: Imitation learning-based, method: Diffusion Policy, sr: [0.402, 0.123, 0.026, 0.008, 0.000], avg_len: 0.56}
  - {category: Imitation learning-based, method: 3D Diffusor Actor, sr: [0.922, 0.787, 0.639, 0.512, 0.412], avg_len: 3.27}
  - {category: VLA-based, method: Robo-Flamingo, sr: [0.824, 0.619, 0.466, 0.331, 0.235], avg_len: 2.47}
  - {category: VLA-based, method: 3D-VLA, sr: [0.447, 0.163, 0.081, 0.016, 0.000], avg_len: 0.71}
  - {category: VLA-based, method: OpenVLA, sr: [0.913, 0.778, 0.620, 0.521, 0.435], avg_len: 3.27}
  - {category: VLA-based, method: Pi0, sr: [0.938, 0.850, 0.767, 0.681, 0.599], avg_len: 3.92}
  - {category: World model-based, method: Susie, sr: [0.870, 0.690, 0.490, 0.380, 0.260], avg_len: 2.69}
  - {category: World model-based, method: Uni-Pi, sr: [0.560, 0.160, 0.080, 0.080, 0.040], avg_len: 0.92}
  - {category: World model-based, method: GR-1, sr: [0.854, 0.712, 0.596, 0.497, 0.401], avg_len: 3.06}
  - {category: World model-based, method: Vidman, sr: [0.915, 0.764, 0.682, 0.592, 0.467], avg_len: 3.42}
  - {category: World model-based, method: VPP, sr: [0.909, 0.815, 0.713, 0.620, 0.518], avg_len: 3.58}
  - {category: World model-based, method: MoWM, sr: [0.943, 0.873, 0.812, 0.750, 0.675], avg_len: 4.10}
table2:  # variant: the fusion variant of policy.variants that the row corresponds to
  - {method: MoWM (concat-based fusion), variant: concat, sr: [0.943, 0.873, 0.812, 0.750, 0.675], avg_len: 4.10}
  - {method: MoWM (cross attention-based fusion), variant: cross_attn, sr: [0.936, 0.836, 0.748, 0.665, 0.573], avg_len: 3.80}
  - {method: MoWM (only pixel feature), variant: pixel_only, sr: [0.927, 0.831, 0.741, 0.652, 0.560], avg_len: 3.70}
