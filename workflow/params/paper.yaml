# The paper's run (section 4.1): real CALVIN ABC->D, SVD img2vid as the pixel world model,
# V-JEPA 2 ViT-g tokens for the latent world model, CLIP text; the paper's schedules.
#
#   snakemake --profile workflow/profiles/slurm all --configfile workflow/params/paper.yaml
#
# Edit only the four paths marked EDIT (local folders: nothing is downloaded). The rest is
# the paper's where section 4.1 states it, and VPP's (the paper's pixel world model "as
# implemented in VPP") where the paper defers to it; a value the paper does not give keeps
# params.yaml's default. With `profile: paper` the DAG has no generate_sim_data rule (it reads
# the dataset, never writes it) and no pretrain_encoder rule (the encoder is a checkpoint).
base:
  profile: paper
  threads: null            # every core a job gets
  precision: bf16
data:
  root: /datasets/calvin/task_ABC_D   # EDIT: CALVIN's ABC->D split (training/, validation/)
  format: calvin
eval:                      # CALVIN's protocol: 1,000 chains of 5 subtasks, EP_LEN 360
  num_sequences: 1000
  ep_len: 360
  scene: D
  workers: 8
  threads: null            # every core a job gets, shared by the workers
rollout:                   # the same chains for every variant (3 seeds x 334 = 1,002)
  seeds: [0, 1, 2]
  num_sequences: 334
  ep_len: 360
eval_tasks:
  ep_len: 360
  workers: 2
  threads: null
clips:                     # SVD at 256 px and 16 frames (the current one + 15), as VPP
  image_size: 256
  T: 15
  interval: 1
  chunk: 10                # VPP's CALVIN action chunk
text:
  encoder: clip
  path: /checkpoints/clip-vit-base-patch32      # EDIT: a local CLIP dir (VPP's text encoder)
  max_tokens: 20
encoder:
  pretrained: /checkpoints/vjepa2-vitg-fpc64-256  # EDIT: a local V-JEPA 2 ViT-g dir
tokens:
  grid: 16                 # ViT-g's 16 x 16 patch grid at 256 px, kept
  batch_size: 16
latent_wm:                 # "a 24-layer transformer network with approximately 400M
  width: 1152              # parameters" (tests/test_paper_models.py counts 387M)
  depth: 24
  heads: 16                # 72 channels each
  dropout: 0.0
  batch_size: 16           # global batch 16 (4 per GPU on 4 GPUs)
  steps: 22500             # 75 epochs of 300 steps
  warmup: 1500
  weight_decay: 0.04       # AdamW, cosine schedule, weight decay 0.04 annealed to 0.04
  final_weight_decay: 0.04
  checkpoint_every: 1500
  eval_every: 1500
latent_decoder:
  steps: 6000
  checkpoint_every: 1000
pixel_wm:                  # VPP's fine-tuned SVD img2vid (UNet + VAE)
  pretrained: /checkpoints/svd-robot-calvin-ft  # EDIT: a local SVD img2vid dir
  latent: vae
  residual: false
  scaling_factor: 0.18215
  p_mean: 0.7              # SVD's fine-tuning noise (the default profile's 3.0 is for its UNet)
  steps: 2000              # a short fine-tune of VPP's CALVIN checkpoint (the paper gives no
  #                          number); raise it when starting from SVD img2vid itself
  batch_size: 16
  lr: 1.0e-5
  final_lr: 1.0e-6
  warmup: 500
  checkpoint_every: 1000
  eval_every: 1000
features:
  batch_size: 8
policy:                    # stage 2: 7,000 steps of batch 28, AdamW lr 1e-4, weight decay 0.05
  steps: 7000
  batch_size: 28
  perception: {}           # the paper's policy: Phi_final and the text, no frame front-end
  lr: 1.0e-4
  weight_decay: 0.05
  warmup: 500
  threads: null
  checkpoint_every: 1000
  eval_every: 1000
  text: phrase             # the instruction's own embedding, as the paper (the default profile's
                           # `task` condition pools a task's training phrases: for its small data)
