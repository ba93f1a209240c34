"""Evaluating a world model over a stacked batch of clips, a chunk of clips at a time."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # torch is imported when a stage runs, not when the CLI is built
    import torch


def clip_chunks(batch: dict[str, torch.Tensor], key: str, batch_size: int
                ) -> Iterator[tuple[float, torch.Tensor, torch.Tensor, torch.Tensor]]:
    """``(weight, x, text, text_mask)`` of each run of ``batch_size`` clips of ``batch``, in
    order: ``x`` is ``batch[key]`` of those clips, ``weight`` their share of all the clips (the
    weights of a mean over the chunks)."""
    n = len(batch[key])
    for i in range(0, n, batch_size):
        x = batch[key][i:i + batch_size]
        yield len(x) / n, x, batch["text"][i:i + batch_size], batch["text_mask"][i:i + batch_size]


@contextmanager
def eval_mode(model: Any) -> Iterator[None]:
    """``model`` in eval mode for the block, its training mode restored after it."""
    was = model.training
    model.eval()
    try:
        yield
    finally:
        model.train(was)
