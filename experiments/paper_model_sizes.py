"""Figures of the paper's models cited in the README and issue 18's note: the parameters of
each model of workflow/params/paper.yaml at its real shape (mowm.paper_models, built in
FakeTensorMode: no weights) and the process's peak RSS.

    python experiments/paper_model_sizes.py
"""

from __future__ import annotations

import resource

from torch._subclasses.fake_tensor import FakeTensorMode

from mowm.config import ROOT, load_params
from mowm.paper_models import build_world_models, parameters


def main() -> None:
    params = load_params(ROOT / "params.yaml", ROOT / "workflow" / "params" / "paper.yaml")
    with FakeTensorMode(allow_non_fake_inputs=True):
        m = build_world_models(params, init=False)
        sizes = {"encoder (ViT-g)": m.encoder, "text (CLIP ViT-B/32)": m.text,
                 "pixel WM UNet (SVD)": m.pixel.unet, "pixel WM VAE (SVD)": m.pixel.codec.vae,
                 "latent WM F": m.latent}
        for name, module in sizes.items():
            print(f"{name}: {parameters(module) / 1e6:.1f}M parameters")
        print(f"Phi_pixel channels (eq. 3): {m.pixel.c_low}")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GB")


if __name__ == "__main__":
    main()
