"""Sanity check (not a policy): a deterministic MLP regression from (robot_obs, scene_obs,
instruction) to the action chunk, on 1,000 held-out training clips: how predictable the
demonstrations are from the privileged state.

    python experiments/sanity_mlp_bc.py <run dir>/data [hidden] [steps]
"""

import json
import sys
import time

import numpy as np
import torch

from mowm.encoders.text import load_text_embeddings

torch.manual_seed(0)
torch.set_num_threads(1)
root = sys.argv[1]
text = load_text_embeddings(f"{root}/text/default/text_embeddings.npz")


def load(split):
    idx = np.load(f"{root}/clips/default/{split}/index.npz", allow_pickle=False)
    meta = json.load(open(f"{root}/clips/default/{split}/meta.json"))
    rows = idx["clip_frame_rows"][:, 0]
    anns = meta["lang"]["ann"]
    tp = text.pooled[text.rows([anns[i] for i in idx["lang_index"]])]
    x = np.concatenate([idx["robot_obs"][rows], idx["scene_obs"][rows]], 1)
    return (
        torch.tensor(x, dtype=torch.float32),
        torch.tensor(tp, dtype=torch.float32),
        torch.tensor(idx["actions"][:, :, :], dtype=torch.float32),
    )


X, Tp, Y = load("training")
n = len(X)
perm = torch.randperm(n)
te = perm[:1000]
tr = perm[1000:]
mu, sd = X[tr].mean(0), X[tr].std(0) + 1e-3
Xn = (X - mu) / sd
H = int(sys.argv[2]) if len(sys.argv) > 2 else 512
net = torch.nn.Sequential(
    torch.nn.Linear(Xn.shape[1] + Tp.shape[1], H),
    torch.nn.GELU(),
    torch.nn.Linear(H, H),
    torch.nn.GELU(),
    torch.nn.Linear(H, H),
    torch.nn.GELU(),
    torch.nn.Linear(H, 16 * 7),
)
opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-4)
inp = torch.cat([Xn, Tp], 1)
var = Y[te][..., :6].var(0).mean()
t0 = time.time()
for step in range(1, int(sys.argv[3]) if len(sys.argv) > 3 else 5001):
    b = tr[torch.randint(len(tr), (256,))]
    loss = ((net(inp[b]).view(-1, 16, 7) - Y[b]) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    if step % 1000 == 0:
        with torch.no_grad():
            p = net(inp[te]).view(-1, 16, 7)
            ptr = net(inp[tr[:2000]]).view(-1, 16, 7)
            e = ((p - Y[te])[..., :6] ** 2).mean()
            etr = ((ptr - Y[tr[:2000]])[..., :6] ** 2).mean()
            g = ((p[..., 6] > 0) == (Y[te][..., 6] > 0)).float().mean()
        print(
            step,
            f"train mse {etr:.4f} heldout mse {e:.4f} var {var:.4f} R2 {1 - e / var:.3f}",
            f"grip {g:.3f} {time.time() - t0:.0f}s",
            flush=True,
        )
