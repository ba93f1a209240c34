"""One DAgger round (Ross et al. 2011) for a trained policy: the expert labels the states the
policy itself visits, and the labels become new CALVIN episodes beside the original ones.

For each task and start on the seen scenes (the valid states and setup chains of ``mowm
eval-tasks``, other rng seeds than its starts), the policy runs with a training phrase of the
task; at every ``--every``-th step (its planning points) the simulator is branched: after one
hold step (whose absolute action records the commanded pose, for ``target_obs``) the scripted
expert plans the task from that state and its next ``--label-steps`` actions are recorded with
their frames (one short episode whose one annotated window starts at the expert's first frame,
the phrase of the rollout), then the simulator is restored and the policy goes on until
success or ``--ep-len`` steps.

The output is a CALVIN-format root (``--out``) whose training split links every frame of
``--source``'s and appends the new episodes (ids after the last original one; scene ranges
``calvin_scene_<X>_dagger``); its validation split links the source's. Preprocess it and train on
it as on any dataset (``data.root``-relative paths as the run directory's ``data/``).

    cd <arm dir> && python experiments/dagger_round.py --source data/calvin_sim \\
        --out <dir>/A --scenes A --first-id 1000000    # and B, C with 2000000, 3000000
    python experiments/dagger_round.py --source <arm dir>/data/calvin_sim \\
        --merge <dir>/A <dir>/B <dir>/C --out <new run>/data/calvin_sim
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def snapshot(env) -> tuple:
    r = env.robot
    return (env.pb.saveState(), r.target_pos.copy(), r.target_orn.copy(), r.gripper_action,
            dict(env.lights), env._button_down, getattr(env, "last_abs_action", None))


def restore(env, snap: tuple) -> None:
    sid, pos, orn, grip, lights, button, last = snap
    env.pb.restoreState(sid)
    env.pb.removeState(sid)
    r = env.robot
    r.target_pos, r.target_orn, r.gripper_action = pos, orn, grip
    env.lights, env._button_down, env.last_abs_action = lights, button, last
    env.tick += 1  # images of the branch are stale


def start_pool(task: str) -> list:
    """The valid initial states with the shortest setup chain for ``task`` (as eval-tasks)."""
    from mowm.sim.report import setup_chain
    from mowm.sim.sequences import valid_initial_states

    chains = [(s, setup_chain(s, task)) for s in valid_initial_states()]
    shortest = min(len(c) for _, c in chains if c is not None)
    return [(s, c) for s, c in chains if c is not None and len(c) == shortest]


def setup_start(env, pool: list, rng: np.random.Generator, ep_len: int, tries: int = 5) -> bool:
    """Reset ``env`` to a state of ``pool`` and let the expert run its setup chain (as
    ``mowm eval-tasks`` does); False when ``tries`` draws all fail."""
    from mowm.sim.expert import Expert
    from mowm.sim.report import run_task
    from mowm.sim.states import scene_obs_for_state
    from mowm.sim.tasks import Tasks

    oracle = Tasks()
    for _ in range(tries):
        state, chain = pool[int(rng.integers(len(pool)))]
        env.reset(scene_obs=scene_obs_for_state(state, env.layout, rng))
        if all(run_task(env, Expert(env), oracle, c, ep_len)[0] for c in chain):
            return True
    return False


def record_branch(env, obs: dict, plan, steps: int) -> list[dict] | None:
    """Frames of one branch: a hold step first (its absolute action is the commanded pose the
    expert starts from, which ``target_obs`` of the next frame reads), then ``steps`` expert
    actions, then the last observation; None if the plan ends sooner."""
    from mowm.data.play import clean_action, frame_arrays, rendered

    def hold() -> np.ndarray:
        a = np.zeros(7)
        a[6] = float(env.robot.gripper_action)
        return a

    seg = []
    for i in range(steps + 1):
        if i == 0:
            a = hold()
        else:
            try:
                a = clean_action(next(plan))
            except StopIteration:
                plan.close()
                return None
        new, _, _, _ = env.step(a)
        seg.append(frame_arrays(obs, a, env.last_abs_action))
        obs = rendered(new)
    plan.close()
    absolute = np.concatenate([env.robot.target_pos, env.robot.target_orn,
                               [float(env.robot.gripper_action)]])
    seg.append(frame_arrays(obs, hold(), absolute))
    return seg


def merge(source: Path, roots: list[Path], out: Path) -> None:
    """One CALVIN root: ``source``'s frames and metadata plus each DAgger root's new episodes."""
    from mowm.data.calvin import CalvinWriter
    from mowm.data.safe_npy import load_pickled_dict

    def meta(split: Path):
        return (np.load(split / "ep_start_end_ids.npy"),
                load_pickled_dict(split / "lang_annotations" / "auto_lang_ann.npy"),
                load_pickled_dict(split / "scene_info.npy"))

    eps, lang, scenes = meta(source / "training")
    (out / "training").mkdir(parents=True, exist_ok=False)
    os.symlink(os.path.abspath(source / "validation"), out / "validation")
    for f in os.scandir(source / "training"):
        if f.name.startswith("episode_"):
            os.symlink(os.path.abspath(f.path), out / "training" / f.name)
    all_eps, indx = [eps], list(lang["info"]["indx"])
    ann, task, emb = list(lang["language"]["ann"]), list(lang["language"]["task"]), \
        [lang["language"]["emb"]]
    n0, w0 = len(eps), len(indx)
    for root in roots:
        e, lg, sc = meta(root / "training")
        new = e[n0:]
        all_eps.append(new)
        indx += list(lg["info"]["indx"])[w0:]
        ann += list(lg["language"]["ann"])[w0:]
        task += list(lg["language"]["task"])[w0:]
        emb.append(lg["language"]["emb"][w0:])
        scenes.update({k: v for k, v in sc.items() if k.endswith("_dagger")})
        for a, b in new:
            for i in range(int(a), int(b) + 1):
                name = f"episode_{i:07d}.npz"
                os.symlink(os.path.realpath(root / "training" / name), out / "training" / name)
    with CalvinWriter(out / "training") as w:
        w.commit(np.concatenate(all_eps), scenes,
                 {"info": {"episodes": list(lang["info"].get("episodes", [])), "indx": indx},
                  "language": {"ann": ann, "task": task, "emb": np.concatenate(emb)}})
    print(f"merged {sum(len(e) for e in all_eps[1:])} DAgger episodes into {out}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", default="state")
    p.add_argument("--params", nargs="*", default=["params.yaml", "overlay.yaml"])
    p.add_argument("--source", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--scenes", nargs="*", default=["A", "B", "C"])
    p.add_argument("--tasks", nargs="*")
    p.add_argument("--starts", type=int, default=2)
    p.add_argument("--every", type=int, default=8)
    p.add_argument("--label-steps", type=int, default=16)
    p.add_argument("--ep-len", type=int, default=360)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--first-id", type=int, help="id of the first new frame (default: after "
                   "the source's last); distinct ranges let runs per scene be merged")
    p.add_argument("--merge", nargs="*", type=Path, help="instead of a round: the DAgger roots "
                   "to combine with --source into --out")
    args = p.parse_args()
    if args.merge:
        return merge(args.source, args.merge, args.out)
    import torch

    from mowm.config import load_params
    from mowm.data.calvin import CalvinWriter, frame_name
    from mowm.data.play import rendered
    from mowm.data.safe_npy import load_pickled_dict
    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.sim.expert import Expert
    from mowm.sim.task_specs import TASK_NAMES
    from mowm.sim.tasks import Tasks

    torch.set_num_threads(1)
    params = load_params(*args.params)
    load_policies()
    src = args.source / "training"
    eps = np.load(src / "ep_start_end_ids.npy")
    lang = load_pickled_dict(src / "lang_annotations" / "auto_lang_ann.npy")
    scenes = load_pickled_dict(src / "scene_info.npy")
    phrases: dict[str, list[int]] = {}
    for i, t in enumerate(lang["language"]["task"]):
        phrases.setdefault(str(t), []).append(i)
    next_id = args.first_id or int(eps[:, 1].max()) + 1
    out = args.out / "training"
    out.mkdir(parents=True, exist_ok=False)
    for f in os.scandir(src):
        if f.name.startswith("episode_"):
            os.symlink(os.path.abspath(f.path), out / f.name)
    os.symlink(os.path.abspath(args.source / "validation"), args.out / "validation")
    new_eps, new_idx, new_ann, new_task, new_emb = [], [], [], [], []
    oracle = Tasks()
    tasks = args.tasks or list(TASK_NAMES)
    stats = {"rollouts": 0, "policy_successes": 0, "segments": 0, "setup_failed": 0}
    t0 = time.perf_counter()
    with CalvinWriter(out) as w:
        for scene in args.scenes:
            env = make_env(params, scene, render=True)
            planner = POLICIES.get(f"mowm_{args.variant}")(env, params)
            first = next_id
            for task in tasks:
                pool = start_pool(task)
                for k in range(args.starts):
                    rng = np.random.default_rng([args.seed, ord(scene), TASK_NAMES.index(task), k])
                    if not setup_start(env, pool, rng, args.ep_len):
                        stats["setup_failed"] += 1
                        continue
                    row = int(rng.choice(phrases[task]))
                    phrase = str(lang["language"]["ann"][row])
                    obs, start = env.get_obs(), env.get_info()
                    planner.reset()
                    stats["rollouts"] += 1
                    for n in range(args.ep_len):
                        if n % args.every == 0:  # branch: the expert's next actions from here
                            snap = snapshot(env)
                            seg = record_branch(env, rendered(obs), Expert(env).plan(task),
                                                args.label_steps)
                            if seg is not None:
                                for j, fr in enumerate(seg):
                                    w.write_frame(next_id + j, **fr)
                                new_eps.append((next_id, next_id + len(seg) - 1))
                                new_idx.append((next_id + 1, next_id + 1))  # the expert's start
                                new_ann.append(phrase)
                                new_task.append(task)
                                new_emb.append(lang["language"]["emb"][row])
                                next_id += len(seg)
                                stats["segments"] += 1
                            restore(env, snap)
                            obs = env.get_obs()
                        obs, _, _, info = env.step(planner.step(obs, phrase))
                        if oracle.get_task_info_for_set(start, info, {task}):
                            stats["policy_successes"] += 1
                            break
                print(json.dumps({"scene": scene, "task": task, **stats,
                                  "s": round(time.perf_counter() - t0)}), flush=True)
            if next_id > first:
                scenes[f"calvin_scene_{scene}_dagger"] = [first, next_id - 1]
            env.close()
        all_eps = np.concatenate([eps, np.asarray(new_eps, dtype=eps.dtype).reshape(-1, 2)])
        language = {"ann": list(lang["language"]["ann"]) + new_ann,
                    "task": list(lang["language"]["task"]) + new_task,
                    "emb": np.concatenate([lang["language"]["emb"],
                                           np.asarray(new_emb).reshape(-1, 1,
                                                                       lang["language"]["emb"]
                                                                       .shape[-1])])}
        info = {"episodes": list(lang["info"].get("episodes", [])),
                "indx": list(lang["info"]["indx"]) + new_idx}
        w.commit(all_eps, scenes, {"info": info, "language": language})
    assert (out / frame_name(int(all_eps[-1, 1]))).exists()
    (args.out / "dagger.json").write_text(json.dumps({**stats, "args": {
        k: str(v) for k, v in vars(args).items()}}, indent=1) + "\n")
    print(json.dumps(stats))


if __name__ == "__main__":
    main()
