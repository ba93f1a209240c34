#!/usr/bin/env bash
# Session 28: CALVIN's gripper camera for `none` (policy.cameras: [rgb_gripper]) against the
# same policy without it, training seed 0, on the upstream of session 27's main job (a fresh
# clone of ccd2c77: its clips, text, features and world models), made by
#   python experiments/gripper_camera.py --run-dir <that run> --work <dir> --seeds 0 \
#       --out experiments/results/s28/gripper_camera.jsonl
# with each arm's evaluation folders copied to experiments/results/s28/gripper/<arm>-s0/.
# Also the plain arm against 6867694's `none` (s24/off_run, s22), which it should reproduce.
# Run from the repository root: bash experiments/s28_gripper_compare.sh
set -euo pipefail
R=experiments/results/s28/gripper
O=experiments/results/s24/off_run/results/eval
for split in seen unseen; do
  scene=$([ $split = seen ] && echo seen || echo D)
  python experiments/chains_compare.py \
      --pair "gripper-plain=$R/gripper-s0/chains_$split,$R/plain-s0/chains_$split" \
      --pair "plain-6867694=$R/plain-s0/chains_$split,$O/mowm_none_$scene" \
      > $R/chains_$split.md
done
python experiments/task_compare.py \
    --arm "plain=$R/plain-s0/eval_tasks/results.json" \
    --arm "gripper=$R/gripper-s0/eval_tasks/results.json" \
    --arm "off_6867694=experiments/results/s22/new_default_none_tasks.json" \
    --diff gripper plain > $R/tasks.md
