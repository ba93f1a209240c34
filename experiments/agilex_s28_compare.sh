#!/usr/bin/env bash
# Session 28: the AgileX policies with and without the two wrist cameras (policy.cameras,
# workflow/params/agilex_wrist.yaml), `none` and `concat`, training seeds 0 and 1, on one run's
# clips, world models and feature cache (a fresh clone of f0b69a1, `snakemake --cores 2 all
# --configfile workflow/params/agilex.yaml --until cache_features train_latent_decoder`), each
# arm made by
#   python experiments/agilex_train_seeds.py --run <clone> --work <dir> --seed S \
#       --variants none concat --jobs 1 --eval-threads 1 [--overlay workflow/params/agilex_wrist.yaml] \
#       --out experiments/results/agilex_s28/cameras.jsonl
# and its evaluation folders copied to experiments/results/agilex_s28/<arm>_s<S>/mowm_<v>/.
# Episode-paired success differences; run from the repository root:
#   bash experiments/agilex_s28_compare.sh
set -euo pipefail
R=experiments/results/agilex_s28
pairs() { for s in 0 1; do for v in $3; do
  echo "--pair ${v}_s$s=$R/$1_s$s/mowm_$v,$R/$2_s$s/mowm_$v"; done; done; }
# shellcheck disable=SC2046
python experiments/chains_compare.py --agilex --pooled $(pairs wrist plain "none concat") \
    > $R/wrist_vs_plain.md
vs() { for s in 0 1; do echo "--pair $1_s$s=$R/$1_s$s/mowm_concat,$R/$1_s$s/mowm_none"; done; }
# shellcheck disable=SC2046
python experiments/chains_compare.py --agilex --pooled $(vs plain) > $R/concat_vs_none.md
# shellcheck disable=SC2046
python experiments/chains_compare.py --agilex --pooled $(vs wrist) > $R/concat_vs_none_wrist.md
