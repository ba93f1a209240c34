"""What the sanity MLPs (``sanity_mlp_bc.py``, ``sanity_mlp_diff.py``) read: the privileged
state, pooled instruction and action chunk of every clip of a split, and a held-out cut of it."""

from __future__ import annotations

import json

import numpy as np
import torch

from mowm.encoders.text import load_text_embeddings


def state_clips(root: str, split: str = "training"
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Float32 ``(state, text, actions)`` of the clips of ``split`` under the data dir ``root``:
    (robot_obs, scene_obs) of the current frame [N, 39], the pooled instruction embedding
    [N, D] and the action chunk [N, chunk, 7]."""
    text = load_text_embeddings(f"{root}/text/default/text_embeddings.npz")
    idx = np.load(f"{root}/clips/default/{split}/index.npz", allow_pickle=False)
    with open(f"{root}/clips/default/{split}/meta.json") as f:
        meta = json.load(f)
    rows = idx["clip_frame_rows"][:, 0]
    anns = meta["lang"]["ann"]
    tp = text.pooled[text.rows([anns[i] for i in idx["lang_index"]])]
    x = np.concatenate([idx["robot_obs"][rows], idx["scene_obs"][rows]], 1)
    return (torch.tensor(x, dtype=torch.float32), torch.tensor(tp, dtype=torch.float32),
            torch.tensor(idx["actions"], dtype=torch.float32))


def heldout_split(x: torch.Tensor, n_heldout: int = 1000
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(heldout, train, x_normed)``: a random permutation's first ``n_heldout`` clips held
    out (one ``torch.randperm`` draw), the rest for training, and ``x`` standardised with the
    training clips' mean and std (+ 1e-3)."""
    perm = torch.randperm(len(x))
    te, tr = perm[:n_heldout], perm[n_heldout:]
    mu, sd = x[tr].mean(0), x[tr].std(0) + 1e-3
    return te, tr, (x - mu) / sd
