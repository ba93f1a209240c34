"""``torchrun`` DDP support of the shared trainer: process group, device, gathering.

With ``WORLD_SIZE`` > 1 (set by ``torchrun``) the process group is initialised with NCCL on
GPUs and gloo on CPU; otherwise everything is a no-op on one process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """This process's place in the job."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    initialized_here: bool = False

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that logs and writes checkpoints."""
        return self.rank == 0


def setup_distributed() -> DistInfo:
    """Read torchrun's environment; initialise the process group if WORLD_SIZE > 1."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    cuda = torch.cuda.is_available()
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if cuda:
        torch.cuda.set_device(local)
    device = torch.device("cuda", local) if cuda else torch.device("cpu")
    if world <= 1:
        return DistInfo(device=device)
    here = False
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if cuda else "gloo")
        here = True
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local,
                    device=device, initialized_here=here)


def launch_rank() -> int:
    """This process's rank as ``torchrun`` set it (``RANK``; 0 without torchrun), readable
    before the process group exists: in a training stage rank 0 alone writes the output."""
    return int(os.environ.get("RANK", "0"))


def same_on_every_rank(digest: str, info: DistInfo) -> bool:
    """Whether every rank holds the same ``digest`` (True on one process)."""
    return len(set(gather_objects(digest, info))) == 1


def teardown_distributed(info: DistInfo) -> None:
    """Destroy the process group if :func:`setup_distributed` created it."""
    if info.initialized_here and dist.is_initialized():
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    """Wait for every rank (no-op on one process)."""
    if info.world_size > 1:
        dist.barrier()


def gather_objects(obj: Any, info: DistInfo) -> list[Any]:
    """``obj`` of every rank, in rank order (``[obj]`` on one process)."""
    if info.world_size == 1:
        return [obj]
    out: list[Any] = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out


__all__ = ["DistInfo", "barrier", "gather_objects", "launch_rank", "same_on_every_rank",
           "setup_distributed", "teardown_distributed"]
