"""Do the policy's image inputs say where things are?

Ridge probes from each representation of a clip's current frame to the state the `state`
diagnostic reads directly: the three blocks' xy, the TCP's xyz and the slider and drawer
joints. Fitted on the training clips of four fifths of the training episodes; R^2 per target
on the clips of the other fifth (`seen`: new layouts of the training scenes) and on scene D
(`unseen`). The ridge strength is chosen on `seen` from a grid. A representation that cannot
locate the blocks linearly gives a policy on it little to ground "lift the red block" in.

Representations (all of the clip's first frame, ``clip_frame_rows[:, 0]``):

* ``raw16`` / ``raw32``: the RGB frame average-pooled to 16 x 16 / 32 x 32 (the pixels);
* ``tokens``: the frozen V-JEPA 2 encoder's 4 x 4 tokens (``data/tokens``), E(x_0);
* ``phi_latent``: the latent world model's first predicted step (eq. 2), as the policy gets it;
* ``phi_pixel``: the pixel world model's first future step of the single features() pass (eq. 3).

    python experiments/feature_probe.py --run-dir <run> \
        --out experiments/results/feature_probe.jsonl

With ``--policy <model dir>`` (a policy trained with ``policy.perception.aux_objects``)
the row is instead its own auxiliary read-out of the keypoints: R^2 per target on every
fifth training frame (``train``: frames it trained on, a fit) and on scene D (``unseen``).

    python experiments/feature_probe.py --run-dir <run> --policy <arm>/models/policy/default/none \
        --out experiments/results/feature_probe.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

TARGETS = {
    "red_xy": ("scene", [6, 7]), "blue_xy": ("scene", [12, 13]), "pink_xy": ("scene", [18, 19]),
    "tcp_xyz": ("robot", [0, 1, 2]), "slider": ("scene", [0]), "drawer": ("scene", [1]),
}
LAMBDAS = (1e-1, 1e0, 1e1, 1e2, 1e3, 1e4)


def load_split(run: Path, split: str, profile: str) -> dict:
    clips = run / "data/clips" / profile / split
    idx = np.load(clips / "index.npz")
    rows = idx["clip_frame_rows"][:, 0]
    frames = np.load(clips / "frames.npy", mmap_mode="r")
    f = np.asarray(frames[rows], dtype=np.float32) / 255.0  # [N, H, W, 3]
    n, h, w, _ = f.shape
    reps = {}
    for size in (16, 32):
        k = h // size
        reps[f"raw{size}"] = f.reshape(n, size, k, size, k, 3).mean((2, 4)).reshape(n, -1)
    tok = np.load(run / "data/tokens" / profile / split / "tokens.npy", mmap_mode="r")
    reps["tokens"] = np.asarray(tok[rows], dtype=np.float32).reshape(n, -1)
    feats = run / "data/features" / profile / split
    for s in ("phi_latent", "phi_pixel"):
        a = np.load(feats / f"{s}.npy", mmap_mode="r")
        reps[s] = np.asarray(a[:, 0], dtype=np.float32).reshape(n, -1)
    ys = {}
    for name, (src, cols) in TARGETS.items():
        obs = idx["scene_obs"] if src == "scene" else idx["robot_obs"]
        ys[name] = obs[rows][:, cols].astype(np.float64)
    return {"reps": reps, "y": ys, "episode": idx["episode"]}


def ridge_paths(x: np.ndarray, y: np.ndarray, lams) -> dict:
    """Ridge weights of standardised x for each strength (one Gram matrix for all)."""
    mu, sd = x.mean(0), x.std(0) + 1e-6
    xs = (x - mu) / sd
    ym = y.mean(0)
    gram, xty = xs.T @ xs, xs.T @ (y - ym)
    out = {}
    for lam in lams:
        w = np.linalg.solve(gram + lam * len(xs) * 1e-3 * np.eye(xs.shape[1]), xty)
        out[lam] = (lambda z, w=w: ((z - mu) / sd) @ w + ym)
    return out


def r2(y: np.ndarray, p: np.ndarray) -> float:
    return float(1.0 - ((y - p) ** 2).sum() / ((y - y.mean(0)) ** 2).sum())


def policy_readout(run: Path, profile: str, model: Path) -> dict:
    """R^2 of a `none` policy's auxiliary keypoint read-out per target (``--policy``)."""
    import torch

    from mowm.policy import load_policy
    from mowm.policy.perception import AUX_COLUMNS

    torch.set_num_threads(1)
    p = load_policy(model)
    cols = list(AUX_COLUMNS)
    row: dict = {"rep": f"policy:{model}"}
    for split in ("training", "validation"):
        clips = run / "data/clips" / profile / split
        idx = np.load(clips / "index.npz")
        frames = np.load(clips / "frames.npy", mmap_mode="r")
        rows = np.unique(idx["clip_frame_rows"][:, 0])
        if split == "training":
            rows = rows[idx["frame_ids"][rows] % 5 == 0][:3000]
        out = []
        with torch.no_grad():
            for i in range(0, len(rows), 256):
                f = torch.from_numpy(np.asarray(frames[rows[i:i + 256]])).permute(0, 3, 1, 2)
                _, xy = p.perception.keypoints(f.float() / 127.5 - 1.0)
                z = p.perception.aux_head(xy.flatten(1))
                out.append(p.perception.aux_norm.unnormalize(z).numpy())
        pred, y = np.concatenate(out), idx["scene_obs"][rows][:, cols]
        key = "train" if split == "training" else "unseen"
        for name, c in (("slider", [0]), ("drawer", [1]), ("red_xy", [6, 7]),
                        ("blue_xy", [8, 9]), ("pink_xy", [10, 11])):
            row.setdefault(name, {})[key] = round(r2(y[:, c], pred[:, c]), 3)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--profile", default="default")
    ap.add_argument("--reps", nargs="+", default=["raw16", "raw32", "tokens", "phi_latent",
                                                   "phi_pixel"])
    ap.add_argument("--policy", type=Path, help="a policy with policy.perception.aux_objects")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    if args.policy is not None:
        row = policy_readout(args.run_dir, args.profile, args.policy)
        print(json.dumps(row), flush=True)
        with args.out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        return
    train = load_split(args.run_dir, "training", args.profile)
    val = load_split(args.run_dir, "validation", args.profile)
    held = train["episode"] % 5 == 0
    for rep in args.reps:
        t0 = time.time()
        x = train["reps"][rep].astype(np.float64)
        xv = val["reps"][rep].astype(np.float64)
        row = {"rep": rep, "dim": int(x.shape[1]), "run": str(args.run_dir),
               "fit_clips": int((~held).sum()), "seen_clips": int(held.sum()),
               "unseen_clips": int(len(xv))}
        names = list(TARGETS)
        cols = np.cumsum([0] + [train["y"][k].shape[1] for k in names])
        y = np.concatenate([train["y"][k] for k in names], 1)
        yv = np.concatenate([val["y"][k] for k in names], 1)
        preds = ridge_paths(x[~held], y[~held], LAMBDAS)
        outs = {lam: (f(x[held]), f(xv), f(x[~held])) for lam, f in preds.items()}
        for i, name in enumerate(names):
            c = slice(cols[i], cols[i + 1])
            lam = max(LAMBDAS, key=lambda k: r2(y[held][:, c], outs[k][0][:, c]))
            ph, pv, pf = outs[lam]
            row[name] = {"seen": round(r2(y[held][:, c], ph[:, c]), 3),
                         "unseen": round(r2(yv[:, c], pv[:, c]), 3),
                         "fit": round(r2(y[~held][:, c], pf[:, c]), 3), "lambda": lam}
        row["seconds"] = round(time.time() - t0, 1)
        print(json.dumps(row), flush=True)
        with args.out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
