# Execution profile for a SLURM cluster (edit the values to your site):
#   pip install snakemake-executor-plugin-slurm   # not in environment.lock
#   snakemake --profile workflow/profiles/slurm --configfile workflow/params/paper.yaml all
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
  cpus_per_task: 2
# set-resources:              # per-rule overrides: the GPU training rules
#   train_policy:
#     slurm_partition: "gpu"
#     gpu: 4                  # above 1: the rule runs its stage under torchrun on 4 processes
#     runtime: 1440
#     mem_mb: 64000
#   train_pixel_wm:
#     slurm_partition: "gpu"
#     gpu: 1
