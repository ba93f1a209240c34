"""What the frame front-end (``policy.perception``) costs a policy's training step, per variant
and form: bf16 ms per step (the default profile's precision, one thread as ``train-policy``
runs), the best of interleaved rounds (``probe_timing.best_ms``, so a busy machine slows every
form alike), and the ratio to the same variant without the front-end. The step is
``mowm bench train``'s (:func:`mowm.bench.train.policy_step`: the profile's shapes, a fixed
random batch of ``policy.batch_size``); FLOPs from ``FlopCounterMode``.

```bash
python experiments/perception_cost.py --variants none concat pixel_only cross_attn \
    --out experiments/results/perception_cost.jsonl
python experiments/perception_cost.py --parts --forms once once_c16   # the front-end alone
python experiments/perception_cost.py --variants none concat --forms off once_c16 once_c16_s22 \
    once_c16_kp16 once_c16_kp16_s22 --out experiments/results/perception_cost.jsonl  # session 24
python experiments/perception_cost.py --forms off once_c16_kp16_s22 --threads 2   # session 25:
    # two threads, and (twice at once, --beside ...) one thread beside a neighbour
```
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from probe_timing import best_ms  # noqa: E402

BASE = {"keypoints": 32, "aux_objects": 1.0, "perceived_objects": True}
#: the forms compared, by name: the policy.perception mapping of each ({}: off)
FORMS: dict[str, dict[str, Any]] = {
    "off": {},
    "every_step": {**BASE, "placement": "every_step"},
    "once": {**BASE, "placement": "once"},
    "once_c16": {**BASE, "placement": "once", "keypoint_channels": [16, 16]},
    "once_c16_s22": {**BASE, "placement": "once", "keypoint_channels": [16, 16],
                     "keypoint_strides": [2, 2]},
    "once_c16_kp16": {**BASE, "placement": "once", "keypoint_channels": [16, 16],
                      "keypoints": 16},
    "once_c16_kp16_s22": {**BASE, "placement": "once", "keypoint_channels": [16, 16],
                          "keypoints": 16, "keypoint_strides": [2, 2]},
}


def steps_of(params: Any, variants: list[str], forms: list[str]) -> dict[tuple[str, str], Any]:
    from mowm.bench.peak import count_flops
    from mowm.bench.train import policy_step, step_fn

    out = {}
    for v in variants:
        for f in forms:
            p = dataclasses.replace(params, policy=dataclasses.replace(
                params.policy, perception=FORMS[f]))
            torch.manual_seed(0)
            st = policy_step(p, v)
            fn = step_fn(st, "bf16")
            out[v, f] = (fn, count_flops(fn))
    return out


def parts(batch: int, image: int, forms: list[str], rounds: int, reps: int) -> None:
    """``--parts``: the front-end alone (forward and backward at ``batch``), each form with and
    without its perceived objects, in bf16 autocast and in fp32."""
    from mowm.policy.perception import Perception, perception_settings

    g = torch.Generator().manual_seed(0)
    x, robot = torch.rand(batch, 3, image, image, generator=g), torch.randn(batch, 15, generator=g)
    text, scene = torch.randn(batch, 384, generator=g), torch.randn(batch, 24, generator=g)
    steps = {}
    for f in (f for f in forms if FORMS[f]):
        for objects in (True, False):
            raw = {**FORMS[f], "perceived_objects": objects}
            p = Perception(perception_settings(raw), dim=128, d_text=384, heads=4, ffn_mult=4.0,
                           dropout=0.0, robot_dims=tuple(range(15)), image_size=image).train()
            p.fit_statistics(scene, robot)
            for kind in ("bf16", "fp32"):
                def step(p: Any = p, kind: str = kind) -> None:
                    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=kind == "bf16"):
                        loss = p(x, robot, text).float().sum() + p.aux_loss(scene)
                    loss.backward()
                steps[f, objects, kind] = step
    for (f, objects, kind), ms in best_ms(steps, rounds, reps, warmup=2).items():
        print(f"front-end {f:11s} {'with' if objects else 'without'} perceived objects, "
              f"{kind}: {ms:6.1f} ms forward + backward, batch {batch}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", nargs="*", default=[str(ROOT / "params.yaml")])
    ap.add_argument("--variants", nargs="*", default=["none", "concat"])
    ap.add_argument("--forms", nargs="*", default=list(FORMS))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (train-policy: 1)")
    ap.add_argument("--beside", default=None,
                    help="a label recorded in the rows: what shared the machine (e.g. 'another "
                         "process of this script', to measure a neighbour's cost)")
    ap.add_argument("--parts", action="store_true",
                    help="time the front-end alone instead (forward + backward, bf16 and fp32)")
    args = ap.parse_args()
    from mowm.config import load_params

    torch.set_num_threads(args.threads)
    params = load_params(*args.params)
    if args.parts:
        parts(params.policy.batch_size, params.clips.image_size, args.forms, args.rounds,
              args.reps)
        return
    built = steps_of(params, args.variants, args.forms)
    ms = best_ms({k: fn for k, (fn, _) in built.items()}, args.rounds, args.reps, warmup=2)
    rows = []
    for (v, f), (_, flops) in built.items():
        off = ms.get((v, "off"))
        rows.append({"variant": v, "form": f, "perception": FORMS[f], "ms_per_step": ms[v, f],
                     "gflop_per_step": flops / 1e9,
                     "ratio_to_off": ms[v, f] / off if off else None,
                     "batch_size": params.policy.batch_size, "threads": args.threads,
                     **({"beside": args.beside} if args.beside else {})})
        print(f"{v:12s} {f:11s} {ms[v, f]:7.1f} ms/step  {flops / 1e9:6.1f} GFLOP"
              + (f"  x{ms[v, f] / off:.2f} of off" if off else ""))
    if args.out:
        with args.out.open("a") as fh:
            fh.write("".join(json.dumps(r) + "\n" for r in rows))


if __name__ == "__main__":
    main()
