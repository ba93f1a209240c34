"""Sanity check (not the pipeline's head): an MLP denoiser diffusion (sample prediction,
DDPM 100 / DDIM 10, as policy.*) from (robot_obs, scene_obs, instruction) to the action chunk,
R^2 of DDIM samples on training and 1,000 held-out training clips.

    python experiments/sanity_mlp_diff.py <run dir>/data [steps]
"""

import sys
import time

import torch
from diffusers import DDIMScheduler, DDPMScheduler
from sanity_data import heldout_split, state_clips

torch.manual_seed(0)
torch.set_num_threads(1)
X, tp, Y = state_clips(sys.argv[1])
te, tr, Xn = heldout_split(X)
cond = torch.cat([Xn, tp], 1)
H = 512
C = cond.shape[1]
A = 16 * 7
common = dict(
    num_train_timesteps=100,
    beta_schedule="squaredcos_cap_v2",
    clip_sample=True,
    prediction_type="sample",
    timestep_spacing="trailing",
)
tsch = DDPMScheduler(**common)
ssch = DDIMScheduler(**common)


class Net(torch.nn.Module):
    def __init__(s):
        super().__init__()
        s.c = torch.nn.Sequential(torch.nn.Linear(C + 32, H), torch.nn.GELU())
        s.f = torch.nn.Sequential(
            torch.nn.Linear(H + A, H),
            torch.nn.GELU(),
            torch.nn.Linear(H, H),
            torch.nn.GELU(),
            torch.nn.Linear(H, H),
            torch.nn.GELU(),
            torch.nn.Linear(H, A),
        )

    def forward(s, x, k, c):
        f = torch.arange(16) / 16
        e = k[:, None].float() * torch.exp(-f * 9)[None]
        te = torch.cat([e.sin(), e.cos()], 1)
        return s.f(torch.cat([s.c(torch.cat([c, te], 1)), x.flatten(1)], 1)).view(-1, 16, 7)


net = Net()
opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-4)
var = Y[te][..., :6].var(0).mean()
t0 = time.time()


def sample(c):
    a = torch.randn(len(c), 16, 7, generator=torch.Generator().manual_seed(1))
    ssch.set_timesteps(10)
    for t in ssch.timesteps:
        a = ssch.step(net(a, t.expand(len(c)), c), t, a).prev_sample
    return a


for step in range(1, (int(sys.argv[2]) if len(sys.argv) > 2 else 6000) + 1):
    b = tr[torch.randint(len(tr), (256,))]
    noise = torch.randn(256, 16, 7)
    k = torch.randint(0, 100, (256,))
    loss = ((net(tsch.add_noise(Y[b], noise, k), k, cond[b]) - Y[b]) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    if step % 1000 == 0:
        with torch.no_grad():
            p = sample(cond[te])
            e = ((p - Y[te])[..., :6] ** 2).mean()
            ptr = sample(cond[tr[:1000]])
            etr = ((ptr - Y[tr[:1000]])[..., :6] ** 2).mean()
        print(
            step,
            f"train {etr:.4f} R2 {1 - etr / var:.3f} heldout {e:.4f} R2 {1 - e / var:.3f}",
            f"{time.time() - t0:.0f}s",
            flush=True,
        )
