#!/usr/bin/env bash
# Session 27: the main job with workflow/params/perception.yaml (16 keypoints, maps at 32 x 32;
# a fresh clone of ccd2c77, `snakemake --cores 2 all --configfile workflow/params/perception.yaml`)
# against the same job without the front-end (6867694's rollouts, s24/off_run; 1c2e89b gave the
# same chains) and with session 24's form (maps at 16 x 16, s24/perception_run), each image
# variant paired with its own model at the report's evaluation sizes. Run from the repository
# root: bash experiments/s27_compare.sh
set -euo pipefail
R=experiments/results
N=$R/s27/perception_run/results; O=$R/s24/off_run/results; P=$R/s24/perception_run/results
S=$R/s22  # new_default_<v>_tasks.json: 6867694's eval_tasks results
V="none pixel_only latent_only cross_attn concat adaptive"
pairs() { for v in $V; do echo "--pair $v=$1/eval/mowm_${v}_$3,$2/eval/mowm_${v}_$3"; done; }
files() { local out=(); for v in $V; do out+=("$1"); out[-1]=${out[-1]//@/$v}; done
          (IFS=,; echo "${out[*]}"); }
# shellcheck disable=SC2046
python experiments/chains_compare.py --pooled $(pairs $N $O seen) > $R/s27/perception_vs_off_seen.md
# shellcheck disable=SC2046
python experiments/chains_compare.py --pooled $(pairs $N $O D) > $R/s27/perception_vs_off_unseen.md
# shellcheck disable=SC2046
python experiments/chains_compare.py --pooled $(pairs $N $P seen) > $R/s27/maps32_vs_maps16_seen.md
# shellcheck disable=SC2046
python experiments/chains_compare.py --pooled $(pairs $N $P D) > $R/s27/maps32_vs_maps16_unseen.md
python experiments/task_compare.py \
    --arm "off_6867694=$(files "$S/new_default_@_tasks.json")" \
    --arm "maps16_f693526=$(files "$P/eval_tasks/mowm_@/results.json")" \
    --arm "maps32_ccd2c77=$(files "$N/eval_tasks/mowm_@/results.json")" \
    --diff maps32_ccd2c77 off_6867694 --diff maps32_ccd2c77 maps16_f693526 \
    > $R/s27/perception_tasks.md
