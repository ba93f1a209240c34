"""Figures cited in policy_recipe.md: how much of the expert's subtasks 64-frame annotation
windows cover, how often an evaluation phrase's nearest training phrase (MiniLM, cosine)
belongs to the right task, and how close the pooled embeddings of two instructions that differ
only in the block's colour are (raw, and standardised per dimension over every phrase).

    python experiments/data_language_stats.py <dataset root>/mowm_generate.json
"""

from __future__ import annotations

import json
import sys

import numpy as np

from mowm.encoders.text import embed_sentences
from mowm.sim.language import EVAL_ANNOTATIONS, TRAIN_ANNOTATIONS


def windows(meta_path: str, window: int = 64) -> None:
    jobs = json.load(open(meta_path))["jobs"]
    st = np.array([t["steps"] for j in jobs if j["job"]["split"] == "training"
                   for t in j["tasks"] if t.get("success")])
    print(f"{len(st)} subtasks; longer than {window}: {(st > window).mean():.1%}; frames "
          f"covered by {window}-frame windows: {np.minimum(st, window).sum() / st.sum():.1%}")


def language() -> None:
    tr = [(t, p) for t, ps in TRAIN_ANNOTATIONS.items() for p in ps]
    e = embed_sentences([p for _, p in tr]).reshape(len(tr), -1)
    tasks = list(EVAL_ANNOTATIONS)
    v = embed_sentences([EVAL_ANNOTATIONS[t] for t in tasks]).reshape(len(tasks), -1)
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    near = (v @ e.T).argmax(1)
    wrong = [(t, tr[j][0]) for t, j in zip(tasks, near, strict=True) if tr[j][0] != t]
    print(f"nearest training phrase of the right task: {len(tasks) - len(wrong)}/{len(tasks)};"
          f" confused: {wrong}")


def colour(a: str = "lift the red block from the table",
           b: str = "lift the blue block from the table") -> None:
    phrases = list(dict.fromkeys([p for ps in TRAIN_ANNOTATIONS.values() for p in ps]
                                 + list(EVAL_ANNOTATIONS.values())))
    e = embed_sentences(phrases).reshape(len(phrases), -1).astype(np.float64)
    z = (e - e.mean(0)) / e.std(0)

    def cos(m: np.ndarray) -> float:
        x, y = m[phrases.index(a)], m[phrases.index(b)]
        return float(x @ y / np.linalg.norm(x) / np.linalg.norm(y))

    print(f"cosine of {a!r} and {b!r}: raw {cos(e):.2f}, standardised over "
          f"{len(phrases)} phrases {cos(z):.2f}")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        windows(sys.argv[1])
    language()
    colour()
