"""How much of the scripted demonstrations is idle, and where the long waits are.

Two counts per split: steps whose action leaves the controller's target where it is
(|rel_actions[:6]| below ``--eps``, gripper command unchanged), and of those the ones with the
fingers at rest too (:func:`mowm.data.idle.idle_mask`, what ``clips.idle: drop`` removes).
Then the run lengths, and per task the annotated windows that hold a run of at least
``--long`` idle steps (the expert's blocked ``move`` waits out ``max_steps`` + ``settle``):

    python experiments/idle_actions.py --data data/calvin_sim --split training
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from mowm.data.calvin import open_split
from mowm.data.idle import idle_mask


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(length, last index) of every run of True in ``flags``."""
    out, n = [], 0
    for i, f in enumerate(np.r_[flags, False]):
        if f:
            n += 1
        elif n:
            out.append((n, i - 1))
            n = 0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="data/calvin_sim")
    ap.add_argument("--split", default="training")
    ap.add_argument("--eps", type=float, default=0.02, help="max |rel action| of an idle step")
    ap.add_argument("--long", type=int, default=30, help="a long wait: at least this many steps")
    args = ap.parse_args()
    split = open_split(args.data, args.split)
    windows = np.asarray(split.lang["info"]["indx"]).reshape(-1, 2)
    tasks = list(split.lang["language"]["task"])
    n_all = n_still = n_rest = 0
    lengths: list[int] = []
    long_windows: dict[str, set[int]] = collections.defaultdict(set)
    long_frames: collections.Counter[str] = collections.Counter()
    for s, e in split.ep_start_end_ids:
        fr = split.frames(int(s), int(e), keys=["rel_actions", "robot_obs"])
        rel = fr["rel_actions"]
        still = np.r_[False, (np.abs(rel[1:, :6]).max(axis=1) < args.eps)
                      & (rel[1:, 6] == rel[:-1, 6])]
        rest = idle_mask(rel, fr["robot_obs"], split.layout, args.eps)
        n_all, n_still, n_rest = n_all + len(rel), n_still + int(still.sum()), \
            n_rest + int(rest.sum())
        for length, last in runs(rest):
            lengths.append(length)
            if length >= args.long:
                fid = int(s) + last
                inside = np.flatnonzero((windows[:, 0] <= fid) & (fid <= windows[:, 1]))
                name = tasks[inside[0]] if len(inside) else "outside any window"
                long_windows[name].update(inside.tolist() or [-1])
                long_frames[name] += length
    lens = np.array(lengths)
    print(f"{args.data} {args.split}: {n_all} frames; target unchanged {n_still} "
          f"({100 * n_still / n_all:.1f} %), and the fingers at rest {n_rest} "
          f"({100 * n_rest / n_all:.1f} %) at eps {args.eps}")
    print(f"idle runs (fingers at rest): {len(lens)}, length median {np.median(lens):.0f}, p90 "
          f"{np.percentile(lens, 90):.0f}, max {lens.max()}")
    per_task = collections.Counter(tasks)
    for name, frames in long_frames.most_common():
        if name not in per_task:
            print(f"  {name}: {frames} frames in runs of >= {args.long} idle steps")
            continue
        print(f"  {name}: {len(long_windows[name])} of {per_task.get(name, 0)} windows hold a run"
              f" of >= {args.long} idle steps ({frames} frames)")


if __name__ == "__main__":
    main()
