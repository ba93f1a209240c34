"""How much of the scripted demonstrations is idle: actions that leave the controller's target
where it is (|rel_actions[:6]| below ``--eps``) with the gripper command unchanged.

The expert (mowm.sim.skills) waits with zero arm actions while the measured TCP catches up
with a target already at its waypoint (``move``'s settle), while the fingers close or open
(``hold``) and while a block comes to rest (``wait_still``). robot_obs holds no velocity and
not the target, so a policy at such a state sees the demonstrations answer "do nothing" and
can stall there. This prints the idle fraction, its run lengths, and how far the measured TCP
still moves during idle frames (the settle part):

    python experiments/idle_actions.py --data data/calvin_sim --split training
"""

from __future__ import annotations

import argparse

import numpy as np

from mowm.data.calvin import open_split


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="data/calvin_sim")
    ap.add_argument("--split", default="training")
    ap.add_argument("--eps", type=float, default=0.02, help="max |rel action| of an idle step")
    args = ap.parse_args()
    split = open_split(args.data, args.split)
    idle_runs: list[int] = []
    n_idle = n_all = 0
    moving = []
    for s, e in split.ep_start_end_ids:
        fr = split.frames(int(s), int(e), keys=["rel_actions", "robot_obs"])
        rel, obs = fr["rel_actions"], fr["robot_obs"]
        grip_same = np.r_[False, rel[1:, 6] == rel[:-1, 6]]
        idle = (np.abs(rel[:, :6]).max(axis=1) < args.eps) & grip_same
        n_idle += int(idle.sum())
        n_all += len(idle)
        tcp_step = np.r_[np.linalg.norm(np.diff(obs[:, :3], axis=0), axis=1), 0.0]
        moving.extend(tcp_step[idle].tolist())
        run = 0
        for flag in idle:
            if flag:
                run += 1
            elif run:
                idle_runs.append(run)
                run = 0
        if run:
            idle_runs.append(run)
    runs = np.array(idle_runs)
    mv = np.array(moving)
    print(f"{args.data} {args.split}: {n_all} frames, idle {n_idle} ({100 * n_idle / n_all:.1f} %)"
          f" at eps {args.eps}")
    print(f"idle runs: {len(runs)}, length median {np.median(runs):.0f}, p90 "
          f"{np.percentile(runs, 90):.0f}, max {runs.max()}; frames in runs >= 8: "
          f"{runs[runs >= 8].sum()}")
    print(f"measured TCP motion during idle frames (mm/step): median {1e3 * np.median(mv):.2f}, "
          f"p90 {1e3 * np.percentile(mv, 90):.2f}; idle frames with TCP moving > 1 mm/step: "
          f"{100 * (mv > 1e-3).mean():.1f} %")


if __name__ == "__main__":
    main()
