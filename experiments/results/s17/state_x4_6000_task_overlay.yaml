base: {seed: 0, threads: 1}
policy: {steps: 6000, batch_size: 256, lr: 0.001, warmup: 100, scene_tokens: objects, commanded_pose: true, text: task, threads: 1, eval_every: 6000, checkpoint_every: 6000}
rollout: {seeds: [0], num_sequences: 24, videos: 0}
eval: {workers: 1, videos: 0}
eval_tasks: {workers: 1, starts: 3}
tracking: {uri: sqlite:///mlflow.db}
