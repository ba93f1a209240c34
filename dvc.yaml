# The same stages and commands as the Snakefile (tests/workflow/test_dag_parity.py keeps them
# equal), for `dvc repro`. DVC runs params.yaml as it is (the default profile); overlays such as
# the smoke profile run through Snakemake. A stage reruns when its code or a key it lists under
# `params:` changes.
stages:
  generate_sim_data:
    cmd: mowm generate-sim-data --params params.yaml
    deps:
      - mowm/sim
      - mowm/data
      - mowm/encoders/text.py
    params:
      - base.seed
      - sim
      - data.root
      - data.train_scenes
      - data.val_scenes
      - data.episodes_per_scene
      - data.tasks_per_episode
      - data.val_episodes_per_scene
      - data.ann_window
    outs:
      - ${data.root}

  preprocess_clips:
    cmd: mowm preprocess --no-progress --params params.yaml
    deps:
      - ${data.root}
      - mowm/data/clips.py
      - mowm/data/preprocess.py
      - mowm/data/calvin.py
      - mowm/data/safe_npy.py
    params:
      - base.profile
      - data.root
      - clips
    outs:
      - ${clips.root}/${base.profile}

  eval_expert:
    cmd: mowm eval --policy expert --scene ${eval.scene} --out results/eval/expert_${eval.scene} --params params.yaml
    deps:
      - mowm/eval
      - mowm/sim
    params:
      - base.seed
      - sim
      - eval.scene
      - eval.ep_len
      - eval.chain_length
      - eval.num_sequences
      - eval.videos
      - eval.video_size
      - eval.sequences_seed
    outs:
      - results/eval/expert_${eval.scene}/results.jsonl
    metrics:
      - results/eval/expert_${eval.scene}/results.json:
          cache: false

  sim_report:
    cmd: mowm sim report --out results/sim_report.md --params params.yaml
    deps:
      - mowm/eval
      - mowm/sim
    params:
      - base.seed
      - sim
      - eval.ep_len
      - sim_report
    outs:
      - results/sim_report.md
      - results/sim_report.json
