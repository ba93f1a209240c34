"""Is the demonstrated relative action predictable from what the policy sees?

CALVIN's relative actions are added to the controller's previous *target* pose (mowm.sim.robot,
as calvin_env with ``use_target_pose``), and the target leads the measured TCP of robot_obs by
7 mm on average (26 mm at the 90th percentile; one action unit is 20 mm): the label of a
relative action depends on a quantity robot_obs does not hold. This probe trains the
deterministic regressors of ``state_probe.py`` (representation ``flat`` or ``entity``) on three
problems and scores each by the error of the *commanded target trajectory* it implies, the one
quantity all three share (mm over the chunk, position; on the training episodes' own held-out
clips and on new episodes):

* ``rel``: the chunk of relative actions (today's label) from the state; the trajectory is the
  true previous target plus the cumulated predictions (what a rollout executes);
* ``rel_lag``: the same label with the commanded-minus-measured pose (previous target - TCP,
  position and euler) as an input: the controller state a rollout knows;
* ``pose``: the chunk of absolute targets relative to the current TCP, ``(target_k - tcp) /
  0.02`` (orientation wrapped, / 0.05; the gripper as is), from the state; the trajectory is
  the TCP plus the prediction: position control, executed as absolute actions.

    python experiments/action_target_probe.py --train <run>/data --heldout <heldout>/data \
        --problems rel rel_lag pose --reps flat --seeds 0 1 \
        --out experiments/results/action_target_probe.jsonl
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

from mowm.sim.robot import MAX_REL_ORN, MAX_REL_POS, wrap

sys.path.insert(0, str(Path(__file__).resolve().parent))
from state_probe import (  # noqa: E402 (the same data and regressors)
    MLP,
    Entity,
    emit,
    entity_features,
    fit_probe,
    flat_features,
    load,
    probe_parser,
    standardise,
)


def absolute_actions(root: str) -> np.ndarray:
    """[N_clips, 1 + chunk, 7] the absolute target before the chunk and over it (cached)."""
    cache = Path(root) / "clips/default/training/abs_targets.npy"
    if cache.exists():
        return np.load(cache)
    idx = np.load(f"{root}/clips/default/training/index.npz", allow_pickle=False)
    chunk = idx["actions"].shape[1]
    first = idx["clip_frame_ids"][:, 0]
    out = np.zeros((len(first), 1 + chunk, 7))
    ep = np.load(f"{root}/calvin_sim/training/ep_start_end_ids.npy")
    seg_start = {int(a) for a, _ in ep}
    files: dict[int, np.ndarray] = {}

    def frame(k: int) -> np.lib.npyio.NpzFile:
        if k not in files:
            d = np.load(f"{root}/calvin_sim/training/episode_{k:07d}.npz")
            files[k] = np.concatenate([d["actions"], d["robot_obs"][:6]])
        return files[k]

    for i, f in enumerate(first):
        f = int(f)
        for k in range(chunk):
            out[i, 1 + k] = frame(f + k)[:7]
        if f in seg_start:  # after a reset the target is the measured TCP
            o = frame(f)[7:]
            out[i, 0] = np.concatenate([o, [1.0]])
        else:
            out[i, 0] = frame(f - 1)[:7]
    np.save(cache, out)
    return out


def prepare(root: str) -> dict[str, torch.Tensor]:
    d = load(root)
    a = torch.tensor(absolute_actions(root), dtype=torch.float32)
    tcp, orn = d["robot"][:, :3], d["robot"][:, 3:6]
    d["prev"] = a[:, 0]
    d["target"] = a[:, 1:]
    d["lag"] = torch.cat([(a[:, 0, :3] - tcp) / MAX_REL_POS,
                          torch.as_tensor(wrap((a[:, 0, 3:6] - orn).numpy())) / MAX_REL_ORN], 1)
    pos = (a[:, 1:, :3] - tcp[:, None]) / MAX_REL_POS
    rot = torch.as_tensor(wrap((a[:, 1:, 3:6] - orn[:, None]).numpy())) / MAX_REL_ORN
    d["pose"] = torch.cat([pos, rot, a[:, 1:, 6:]], 2)
    return d


def trajectory(problem: str, pred: torch.Tensor, d: dict, ix) -> torch.Tensor:
    """[n, chunk, 3] the commanded target positions a predicted chunk implies."""
    if problem == "pose":
        return d["robot"][ix, None, :3] + pred[..., :3] * MAX_REL_POS
    return d["prev"][ix, None, :3] + torch.cumsum(pred[..., :3].clamp(-1, 1), 1) * MAX_REL_POS


def run(problem: str, rep: str, seed: int, tr: dict, ho: dict, steps: int) -> dict:
    torch.manual_seed(seed)
    key = "pose" if problem == "pose" else "y"
    ytr = tr[key]
    chunk, adim = ytr.shape[1:]
    extra = problem == "rel_lag"
    if rep == "entity":
        xtr, xho = standardise(entity_features(tr), entity_features(ho))
        rtr, rho = tr["robot"], ho["robot"]
        if extra:
            rtr, rho = torch.cat([rtr, tr["lag"]], 1), torch.cat([rho, ho["lag"]], 1)
        rtr, rho = standardise(rtr, rho)
        net = Entity(xtr.shape[-1], rtr.shape[1], tr["text"].shape[1], chunk * adim)
    else:
        ftr, fho = flat_features(tr, rep), flat_features(ho, rep)
        if extra:
            ftr, fho = torch.cat([ftr, tr["lag"]], 1), torch.cat([fho, ho["lag"]], 1)
        xtr, xho = standardise(ftr, fho)
        rtr, rho = tr["robot"], ho["robot"]
        net = MLP(xtr.shape[1], tr["text"].shape[1], chunk * adim)
    t0 = time.time()
    own = fit_probe(net, xtr, tr["text"], rtr, ytr, steps)
    row = {"problem": problem, "rep": rep, "seed": seed, "steps": steps,
           "train_s": round(time.time() - t0, 1)}
    with torch.no_grad():
        for name, d, x, r, ix in (("own", tr, xtr[own], rtr[own], own),
                                  ("heldout", ho, xho, rho, slice(None))):
            p = net(x, d["text"][ix], r).view(-1, chunk, adim)
            err = (trajectory(problem, p, d, ix) - d["target"][ix, :, :3]).norm(dim=-1) * 1e3
            row[f"{name}_mm"] = round(float(err.mean()), 2)
            row[f"{name}_mm_exec8"] = round(float(err[:, :8].mean()), 2)
            row[f"{name}_mm_first"] = round(float(err[:, 0].mean()), 2)
    return row


def main() -> None:
    ap = probe_parser(__doc__, ["flat"])
    ap.add_argument("--problems", nargs="+", default=["rel", "rel_lag", "pose"])
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    tr, ho = prepare(a.train), prepare(a.heldout)
    for problem in a.problems:
        for rep in a.reps:
            for seed in a.seeds:
                emit({**run(problem, rep, seed, tr, ho, a.steps), "train": a.train,
                      "heldout": a.heldout}, a.out)


if __name__ == "__main__":
    main()
