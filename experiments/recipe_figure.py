"""The policy recipe's learning curve: single-task success against training steps, per batch
size and data size, from the committed arm rows of experiments/policy_recipe.py.

Each point is one arm and training seed (``task_success`` over the 102 starts of ``mowm
eval-tasks`` with 3 starts per task); its data size comes from the arm's run directory
(:data:`EPISODES`). Panels: the privileged ``state`` reference (objects + commanded pose + the
task condition) and ``concat`` against steps, then every arm at the default recipe (6,000 steps
of batch 64, the default data) by variant and settings.

    python experiments/recipe_figure.py --rows experiments/results/policy_recipe17.jsonl \\
        experiments/results/policy_recipe18.jsonl experiments/results/policy_recipe19.jsonl \\
        experiments/results/policy_recipe20.jsonl \\
        --out experiments/results/figures/recipe_task_success.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import yaml

#: episodes per training scene of each run directory the rows name (its last component)
#: ("run": the fresh-clone default run of 77c2bd5 that sessions 19 and 20 trained arms on)
EPISODES = {"r15": 20, "s17": 20, "s18": 20, "r15x4": 80, "run": 20}
#: (panel title, variant, the arm's settings besides steps, batch and lr)
PANELS = (("state (objects + commanded pose + task condition)", "state",
           {"scene_tokens": "objects", "commanded_pose": True, "text": "task"}),
          ("concat (the default recipe)", "concat", {}))
#: the last panel: every arm at the default 6,000 steps of batch 64 on the default data, by
#: variant and settings (what each input and condition adds at the same recipe)
SHORT = {"commanded_pose": "cmd", "text": "task", "scene_tokens": "objects",
         "keypoints": "kp", "aux_objects": "aux", "perceived_objects": "perceived obj."}
#: settings whose label is their value: the keypoint CNN's widths, the tokens' placement
VALUED = {"keypoint_channels": lambda v: "c" + "/".join(map(str, v)),
          "placement": str}
RECIPE_KEYS = ("steps", "batch_size", "lr", "warmup")


def points(rows: list[dict[str, Any]], variant: str, extra: dict[str, Any]
           ) -> list[tuple[int, int, int, int, float]]:
    """``(steps, batch, episodes, seed, task success)`` of the rows of ``variant`` whose
    settings besides the recipe keys are exactly ``extra``."""
    out = []
    for r in rows:
        if r["variant"] != variant or r.get("task_success") is None:
            continue
        policy = yaml.safe_load("{" + r["policy"] + "}")
        if {k: v for k, v in policy.items() if k not in RECIPE_KEYS} != extra:
            continue
        episodes = EPISODES.get(Path(r["run_dir"]).name)
        if episodes is None:
            continue
        out.append((int(policy["steps"]), int(policy["batch_size"]), episodes, int(r["seed"]),
                    float(r["task_success"])))
    return sorted(out)


def at_default(rows: list[dict[str, Any]]) -> list[tuple[str, float]]:
    """``(label, task success)`` of every row at 6,000 steps x batch 64 on 20 episodes."""
    out = []
    for r in rows:
        policy = yaml.safe_load("{" + r["policy"] + "}")
        if (r.get("task_success") is None or policy.get("steps") != 6000
                or policy.get("batch_size") != 64
                or EPISODES.get(Path(r["run_dir"]).name) != 20):
            continue
        extra = [VALUED[k](v) if k in VALUED else SHORT.get(k, k)
                 for k, v in policy.items() if k not in RECIPE_KEYS and v]
        out.append((" + ".join([r["variant"], *extra]) + f" (s{r['seed']})",
                    float(r["task_success"])))
    return sorted(out, key=lambda x: x[1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", nargs="+", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(x) for f in args.rows for x in f.read_text().splitlines() if x.strip()]
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(1, len(PANELS) + 1, figsize=(4 * len(PANELS) + 11, 5),
                             gridspec_kw={"width_ratios": [1] * len(PANELS) + [1.3]},
                             layout="constrained")
    markers = {64: "o", 128: "s", 256: "^"}
    colors = {20: "tab:blue", 80: "tab:orange"}
    for ax, (title, variant, extra) in zip(axes[:-1], PANELS, strict=True):
        seen: set[tuple[int, int]] = set()
        for steps, batch, episodes, seed, success in points(rows, variant, extra):
            label = f"batch {batch}, {episodes} episodes / scene"
            first = (batch, episodes) not in seen
            seen.add((batch, episodes))
            ax.scatter(steps * (1 + 0.03 * seed), success, marker=markers.get(batch, "x"),
                       color=colors.get(episodes, "gray"), label=label if first else None)
            print(f"{variant:8} steps {steps:5} batch {batch:3} episodes {episodes:3} "
                  f"seed {seed}: {success:.3f}")
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(FixedLocator([1500, 3000, 6000]))
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("policy training steps")
        ax.grid(alpha=0.3)
        if seen:
            ax.legend(fontsize=7)
        ax.set_ylim(0, 0.6)
    axes[0].set_ylabel("single-task success (102 starts, seen scenes)")
    bars = at_default(rows)
    ax = axes[-1]
    ax.barh(range(len(bars)), [b for _, b in bars], color="tab:blue")
    ax.set_yticks(range(len(bars)), [label for label, _ in bars], fontsize=7)
    ax.set_xlabel("single-task success (102 starts), 6,000 steps x batch 64")
    ax.set_title("every arm at the default recipe, default data", fontsize=9)
    ax.grid(alpha=0.3, axis="x")
    for label, b in bars:
        print(f"{label:60} {b:.3f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
