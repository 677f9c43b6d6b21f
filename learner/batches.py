"""Minibatch iteration over a dict of equally long tensors (one shuffle per epoch)."""

from __future__ import annotations

from collections.abc import Iterator

import torch


def minibatches(
    data: dict[str, torch.Tensor], batch_size: int, generator: torch.Generator
) -> Iterator[dict[str, torch.Tensor]]:
    """One epoch: shuffle once (a gather per tensor), then yield contiguous slices (views)."""
    size = len(next(iter(data.values())))
    order = torch.randperm(size, generator=generator)
    shuffled = {key: value[order] for key, value in data.items()}
    for start in range(0, size, batch_size):
        yield {key: value[start : start + batch_size] for key, value in shuffled.items()}
