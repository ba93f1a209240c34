"""Figures of policy.text: task cited in mowm/policy/instructions.py and policy_recipe.md
(session 17): of the 34 evaluation phrases, how many reach their own task through the nearest
training phrase (what TaskConditions does at rollout) and through the nearest task mean; of the
training phrases, how many have their own task's mean nearest. On a run's training clips and
text cache (the default data: 30, 29 and 152 of 161):

    python experiments/task_condition_stats.py --run-dir <a DAG working directory>
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import numpy as np

from mowm.encoders.text import load_text_embeddings
from mowm.policy.instructions import TaskConditions, task_phrases
from mowm.sim.language import EVAL_ANNOTATIONS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--profile", default="default")
    a = p.parse_args()
    text = load_text_embeddings(a.run_dir / "data" / "text" / a.profile / "text_embeddings.npz")
    (training,) = glob.glob(str(a.run_dir / "data" / "clips" / a.profile / "training"))
    tc = TaskConditions(text, task_phrases(training))
    by_phrase = by_mean = 0
    for task, phrase in EVAL_ANNOTATIONS.items():
        q = text.pooled[text.rows([phrase])[0]]
        by_phrase += tc.task(phrase) == task
        by_mean += tc.tasks[int(np.argmax(tc.table @ (q / np.linalg.norm(q))))] == task
    own = sum(tc.tasks[int(np.argmax(tc.table @ text.pooled[text.rows([s])[0]]))] == t
              for s, t in tc.task_of.items())
    print(f"evaluation phrases to their task: nearest training phrase {by_phrase} / "
          f"{len(EVAL_ANNOTATIONS)}, nearest task mean {by_mean} / {len(EVAL_ANNOTATIONS)}; "
          f"training phrases nearest their own task's mean: {own} / {len(tc.task_of)}")


if __name__ == "__main__":
    main()
