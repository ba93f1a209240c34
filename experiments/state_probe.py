"""Which representation of the privileged state generalises to unseen block layouts?

Deterministic regressors (not policies) from the current frame's state and the pooled
instruction to the demonstrated action chunk, trained on the clips of one data dir (``--train``,
e.g. the default profile's 60 episodes) and scored on the clips of other episodes
(``--heldout``, new block layouts of the same scenes): R^2 of the arm dims 0-5 over the whole
chunk and over its first ``--executed`` actions, and the gripper sign accuracy. A regressor
predicts the mean, so its R^2 bounds what a sampled chunk can reach; the gap between its own
clips and the held-out episodes is the generalisation gap the policy shows
(experiments/results/policy_recipe.md, session 10).

Representations (``--reps``):

* ``flat``: robot_obs, scene_obs and the text, standardised, into an MLP (the `state` fusion);
* ``rel``: ``flat`` + each block's position minus the TCP's;
* ``layout``: ``rel`` + the scene's fixture positions (drawer handle, slider knob, button,
  switch, from mowm.sim.scenes) minus the TCP's: the layout the `state` policy cannot see;
* ``entity``: one token per object (3 blocks, 4 fixtures), each [type one-hot, pose, pose - TCP,
  state] through one shared MLP FiLM-ed by the text, then self-attention over the tokens and the
  robot token, attention-pooled by a text query: object-centric and weight-shared across colours;
* ``flat_wide``: ``flat`` with 1,024 hidden units (3.2M parameters, more than ``entity``'s 1.2M):
  the capacity control;
* ``entity_nofix``: the same without the fixtures' positions (their tokens carry type and joint
  state only): what the `state` fusion can have without the scene's layout as an input.

    python experiments/state_probe.py --train <run>/data --heldout <heldout>/data \
        --reps flat rel layout entity --seeds 0 1 --out experiments/results/state_probe.jsonl
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from torch import nn

from mowm.encoders.text import load_text_embeddings
from mowm.sim.scenes import get_layout

BLOCKS = ((6, 12), (12, 18), (18, 24))  # scene_obs: red, blue, pink pose (xyz + euler)
FIXTURES = ("drawer", "slider", "button", "switch")


def load(root: str) -> dict[str, torch.Tensor]:
    """Robot / scene state of each clip's current frame, its pooled instruction, its chunk and
    its scene's fixture positions (given the fixture joint states)."""
    text = load_text_embeddings(f"{root}/text/default/text_embeddings.npz")
    idx = np.load(f"{root}/clips/default/training/index.npz", allow_pickle=False)
    with open(f"{root}/clips/default/training/meta.json") as f:
        anns = json.load(f)["lang"]["ann"]
    with open(f"{root}/calvin_sim/mowm_generate.json") as f:
        jobs = [j["job"] for j in json.load(f)["jobs"] if j["job"]["split"] == "training"]
    rows = idx["clip_frame_rows"][:, 0]
    robot, scene = idx["robot_obs"][rows], idx["scene_obs"][rows]
    scenes = [jobs[e]["scene"] for e in idx["episode"]]
    fix = np.zeros((len(rows), 4, 3), np.float32)
    for i, (s, so) in enumerate(zip(scenes, scene, strict=True)):
        lay = get_layout(s)
        fix[i, 0] = lay.drawer_handle(so[1])
        fix[i, 1] = (lay.lid_x(so[0]), lay.knob_y, lay.lid_z)
        fix[i, 2] = (lay.button_x, lay.button_y, 0.0)
        fix[i, 3] = (lay.switch_x, lay.switch_y, 0.0)
    tp = text.pooled[text.rows([anns[i] for i in idx["lang_index"]])]
    t = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return {"robot": t(robot), "scene": t(scene), "text": t(tp), "fix": t(fix),
            "y": t(idx["actions"]), "episode": t(idx["episode"])}


def flat_features(d: dict[str, torch.Tensor], rep: str) -> torch.Tensor:
    tcp = d["robot"][:, :3]
    parts = [d["robot"], d["scene"]]
    if rep in ("rel", "layout"):
        parts += [d["scene"][:, a:a + 3] - tcp for a, _ in BLOCKS]
    if rep == "layout":
        parts.append((d["fix"] - tcp[:, None]).flatten(1))
    return torch.cat(parts, 1)


def entity_features(d: dict[str, torch.Tensor], fixtures: bool = True) -> torch.Tensor:
    """[N, 7, 7 + 6 + 3 + 1]: type one-hot, pose (xyz + euler; fixtures: xyz + 0), pose - TCP
    (xyz), fixture joint state (blocks 0)."""
    n, tcp = len(d["robot"]), d["robot"][:, :3]
    toks = []
    for k in range(7):
        onehot = torch.zeros(n, 7)
        onehot[:, k] = 1
        if k < 3:
            a, b = BLOCKS[k]
            pose, state = d["scene"][:, a:b], torch.zeros(n, 1)
        else:
            xyz = d["fix"][:, k - 3] if fixtures else torch.zeros(n, 3)
            pose = torch.cat([xyz, torch.zeros(n, 3)], 1)
            state = d["scene"][:, [1, 0, 2, 3][k - 3]:][:, :1]  # drawer, slider, button, switch
        rel = pose[:, :3] - tcp if k < 3 or fixtures else torch.zeros(n, 3)
        toks.append(torch.cat([onehot, pose, rel, state], 1))
    return torch.stack(toks, 1)


class MLP(nn.Module):
    def __init__(self, d_in: int, d_text: int, out: int, hidden: int = 512) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d_in + d_text, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, out))

    def forward(self, x, text, robot):
        return self.net(torch.cat([x, text], 1))


class Entity(nn.Module):
    def __init__(self, d_tok: int, d_robot: int, d_text: int, out: int, w: int = 128) -> None:
        super().__init__()
        self.tok = nn.Sequential(nn.Linear(d_tok, w), nn.GELU(), nn.Linear(w, w))
        self.film = nn.Linear(d_text, 2 * w)
        self.robot = nn.Sequential(nn.Linear(d_robot, w), nn.GELU(), nn.Linear(w, w))
        layer = nn.TransformerEncoderLayer(w, 4, 4 * w, 0.0, batch_first=True, norm_first=True)
        self.enc = nn.TransformerEncoder(layer, 2)
        self.query = nn.Linear(d_text, w)
        self.pool = nn.MultiheadAttention(w, 4, batch_first=True)
        self.out = nn.Sequential(nn.Linear(3 * w, 512), nn.GELU(), nn.Linear(512, 512),
                                 nn.GELU(), nn.Linear(512, out))

    def forward(self, x, text, robot):
        scale, shift = self.film(text)[:, None].chunk(2, -1)
        h = self.tok(x) * (1 + scale) + shift
        r = self.robot(robot)
        h = self.enc(torch.cat([r[:, None], h], 1))
        q = self.query(text)[:, None]
        pooled = self.pool(q, h, h, need_weights=False)[0][:, 0]
        return self.out(torch.cat([pooled, h[:, 0], q[:, 0]], 1))


def standardise(tr: torch.Tensor, *others: torch.Tensor):
    dims = tuple(range(tr.ndim - 1))
    mu, sd = tr.mean(dims), tr.std(dims) + 1e-3
    return [(a - mu) / sd for a in (tr, *others)]


def r2(p: torch.Tensor, y: torch.Tensor, steps: int) -> float:
    p, y = p[:, :steps, :6], y[:, :steps, :6]
    return float(1 - ((p - y) ** 2).mean() / y.var(0).mean())


def run(rep: str, seed: int, tr: dict, ho: dict, steps: int, executed: int) -> dict:
    torch.manual_seed(seed)
    chunk, adim = tr["y"].shape[1:]
    if rep.startswith("entity"):
        fix = rep == "entity"
        xtr, xho = standardise(entity_features(tr, fix), entity_features(ho, fix))
        rtr, rho = standardise(tr["robot"], ho["robot"])
        net = Entity(xtr.shape[-1], rtr.shape[1], tr["text"].shape[1], chunk * adim)
    else:
        base = rep.removesuffix("_wide")
        xtr, xho = standardise(flat_features(tr, base), flat_features(ho, base))
        rtr, rho = tr["robot"], ho["robot"]
        net = MLP(xtr.shape[1], tr["text"].shape[1], chunk * adim,
                  hidden=1024 if rep.endswith("_wide") else 512)
    t0 = time.time()
    own = fit_probe(net, xtr, tr["text"], rtr, tr["y"], steps)
    with torch.no_grad():
        po = net(xtr[own], tr["text"][own], rtr[own]).view(-1, chunk, adim)
        ph = net(xho, ho["text"], rho).view(-1, chunk, adim)
    return {"rep": rep, "seed": seed, "steps": steps, "train_s": round(time.time() - t0, 1),
            "params": sum(p.numel() for p in net.parameters()),
            "own_r2": r2(po, tr["y"][own], chunk), "heldout_r2": r2(ph, ho["y"], chunk),
            "own_r2_exec": r2(po, tr["y"][own], executed),
            "heldout_r2_exec": r2(ph, ho["y"], executed),
            "heldout_grip": float(((ph[..., 6] > 0) == (ho["y"][..., 6] > 0)).float().mean())}


def fit_probe(net: nn.Module, x: torch.Tensor, text: torch.Tensor, robot: torch.Tensor,
              y: torch.Tensor, steps: int) -> torch.Tensor:
    """Fit ``net`` to ``y`` [N, chunk, dim] by MSE (AdamW 1e-3, cosine, batch 256) on all but a
    held-out cut of 1,000 of the training episodes' own clips (same layouts); ``net`` is left in
    eval mode. Returns that cut's indices."""
    perm = torch.randperm(len(x))
    own, fit = perm[:1000], perm[1000:]
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for _ in range(steps):
        b = fit[torch.randint(len(fit), (256,))]
        loss = ((net(x[b], text[b], robot[b]).view(y[b].shape) - y[b]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    net.eval()
    return own


def probe_parser(doc: str, reps: list[str]) -> argparse.ArgumentParser:
    """The options a probe script shares: the two clip folders, representations, seeds, steps,
    threads, the JSON-lines output."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--train", required=True)
    ap.add_argument("--heldout", required=True)
    ap.add_argument("--reps", nargs="+", default=reps)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out")
    return ap


def emit(row: dict, out: str | None) -> None:
    """A result row on stdout and, with ``out``, appended to that JSON-lines file."""
    print(json.dumps(row), flush=True)
    if out:
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")


def main() -> None:
    ap = probe_parser(__doc__, ["flat", "rel", "layout", "entity"])
    ap.add_argument("--executed", type=int, default=8)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    tr, ho = load(a.train), load(a.heldout)
    for rep in a.reps:
        for seed in a.seeds:
            emit({**run(rep, seed, tr, ho, a.steps, a.executed), "train": a.train,
                  "heldout": a.heldout, "train_clips": len(tr["y"])}, a.out)


if __name__ == "__main__":
    main()
