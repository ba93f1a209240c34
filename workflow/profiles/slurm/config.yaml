# Execution profile for a SLURM cluster (edit the values to your site):
#   snakemake --profile workflow/profiles/slurm all --configfile workflow/params/paper.yaml
# The executor (snakemake-executor-plugin-slurm) is in environment.lock; every job goes through
# sbatch and its state is read with sacct, so the cluster needs accounting (slurmdbd).
# tests/workflow/test_slurm.py runs the smoke DAG through this file on a one-node cluster
# (.ci/slurm_cluster.sh) and checks its tables against the local run's.
# Parameters never go here: they live in params.yaml and workflow/params/*.yaml overlays.
executor: slurm
jobs: 50                      # jobs queued or running at once
latency-wait: 60              # seconds to wait for outputs on a shared filesystem
printshellcmds: true
rerun-incomplete: true
retries: 1
# software-deployment-method: conda   # build workflow/envs/mowm.yaml on the nodes
default-resources:
  slurm_partition: "cpu"      # your partition
  # slurm_account: "myaccount"
  runtime: 120                # minutes
  mem_mb: 16000
  # no cpus_per_task: each job asks --cpus-per-task = its rule's threads, the torch threads its
  # command pins (base.threads, policy.threads, eval.threads), as under `--cores`
set-resources:                # the GPU rules: one GPU each on the `gpu` partition (--gpus=1)
  train_policy: &gpu_job
    slurm_partition: "gpu"    # your GPU partition
    gpu: 1                    # above 1: the rule runs its stage under torchrun on that many processes
    runtime: 1440             # minutes
  train_pixel_wm: *gpu_job
  train_latent_wm: *gpu_job
  train_latent_decoder: *gpu_job
  pretrain_encoder: *gpu_job
  cache_tokens: *gpu_job      # the frozen encoder's forward pass (ViT-g at the paper's scale)
  cache_features: *gpu_job    # the frozen world models' forward passes
