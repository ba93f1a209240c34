"""The sha256 of a freshly built, seeded policy's state dict (keys and weights), to check that
a refactor builds the same modules with the same initial weights. Run it from two checkouts
and compare (session 28: `none` at f0b69a1's successor 31f2947 and at ca0359a, `frame_cnn`):

    PYTHONPATH=<checkout> python experiments/state_dict_hash.py --variant none
"""

from __future__ import annotations

import argparse
import hashlib

import torch

from mowm.config import load_params
from mowm.policy import Policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="none")
    ap.add_argument("--params", nargs="+", default=["params.yaml"])
    args = ap.parse_args()
    p = load_params(*args.params)
    torch.manual_seed(0)
    m = Policy(p.policy, args.variant, c_low=40, c_latent=64, d_text=384, n_tokens=16,
               image_size=64, T=4, chunk=16)
    h = hashlib.sha256()
    for k, v in m.state_dict().items():
        h.update(k.encode())
        h.update(v.numpy().tobytes())
    print(h.hexdigest())


if __name__ == "__main__":
    main()
