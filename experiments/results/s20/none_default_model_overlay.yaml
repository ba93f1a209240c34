base: {seed: 0, threads: 1}
eval_tasks: {workers: 1, starts: 3}
tracking: {uri: sqlite:///mlflow.db}
