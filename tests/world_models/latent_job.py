"""``python latent_job.py WORK PARAMS...``: ``train_latent_wm`` (the real stage) on the
synthetic clips and token caches in WORK, with the params files PARAMS; run by
test_latent_ddp.py as one process and under ``torchrun`` as two."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from wm_synthetic import HASH  # noqa: E402

from mowm.config import load_params  # noqa: E402
from mowm.world_models.train_latent import train_latent_wm  # noqa: E402


def main() -> None:
    work, files = Path(sys.argv[1]), sys.argv[2:]
    os.chdir(work)
    torch.set_num_threads(1)
    s = train_latent_wm(load_params(*files), encoder_hash=HASH, progress=False)
    print(f"rank {os.environ.get('RANK', '0')}: {s['metrics']}", flush=True)


if __name__ == "__main__":
    main()
