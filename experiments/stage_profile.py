"""Where a training stage's time goes: the shares of a py-spy profile of a running command.

Record a running ``mowm train-policy`` (or any stage) with py-spy (``pip install py-spy``;
sampling, so the stage runs at its own speed), then fold the samples by what the training loop
(``Trainer._loop``) calls, and by the mowm functions anywhere below it:

    py-spy record -p <pid> -d 120 -r 50 -f raw -o profile.txt --nonblocking
    python experiments/stage_profile.py profile.txt
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path


def frames(path: Path) -> list[tuple[list[str], int]]:
    """The stacks of a py-spy ``raw`` (collapsed) file, outermost frame first, with counts."""
    out = []
    for line in path.read_text().splitlines():
        stack, n = line.rsplit(" ", 1)
        out.append((stack.split(";"), int(n)))
    return out


def name(frame: str) -> str:
    """``function (file:line)`` -> ``function file`` (the lines of one function merged)."""
    func, _, where = frame.partition(" (")
    return f"{func} {where.split(':')[0]}" if where else func


def shares(stacks: list[tuple[list[str], int]], loop: str = "Trainer._loop"
           ) -> tuple[int, Counter, Counter]:
    """Samples in all; per callee of ``loop`` (its own time as SELF); per mowm or torch.optim
    function, inclusive (a function counted once per sample)."""
    total, callees, inclusive = 0, Counter(), Counter()
    for stack, n in stacks:
        total += n
        names = [name(f) for f in stack]
        if any(x.startswith(loop) for x in names):
            i = next(i for i, x in enumerate(names) if x.startswith(loop))
            callees[names[i + 1] if i + 1 < len(names) else "SELF"] += n
        for x in set(names):
            if "mowm/" in x or "torch/optim" in x:
                inclusive[x] += n
    return total, callees, inclusive


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("profile", type=Path, help="a py-spy record -f raw file")
    p.add_argument("--top", type=int, default=25)
    args = p.parse_args()
    total, callees, inclusive = shares(frames(args.profile))
    print(f"{total} samples\n\n| what the training loop calls | share |\n|---|---|")
    for k, v in callees.most_common(args.top):
        print(f"| `{k}` | {100 * v / total:.1f} % |")
    print("\n| mowm / optimiser function (inclusive) | share |\n|---|---|")
    for k, v in inclusive.most_common(args.top):
        print(f"| `{k}` | {100 * v / total:.1f} % |")


if __name__ == "__main__":
    main()
