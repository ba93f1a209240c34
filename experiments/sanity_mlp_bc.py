"""Sanity check (not a policy): a deterministic MLP regression from (robot_obs, scene_obs,
instruction) to the action chunk, on 1,000 held-out training clips: how predictable the
demonstrations are from the privileged state.

    python experiments/sanity_mlp_bc.py <run dir>/data [hidden] [steps]
"""

import sys
import time

import torch
from sanity_data import heldout_split, state_clips

torch.manual_seed(0)
torch.set_num_threads(1)
X, Tp, Y = state_clips(sys.argv[1])
te, tr, Xn = heldout_split(X)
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
