"""Gradient-norm clipping at half the cost of ``torch.nn.utils.clip_grad_norm_`` on CPU.

For small nets the torch function is mostly Python: grouping the tensors by device and dtype,
grad-mode contexts and checks, about 150 us a call for a 64x64 actor and critic, and PPO calls it
320 times an iteration. This is the same computation as its ``foreach`` path (the norm of the
per-tensor L2 norms, then one in-place multiply by ``min(1, max_norm / (norm + 1e-6))``) for
tensors on one device with one dtype, and gives the same bits (``tests/test_gradients.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


@torch.no_grad()
def clip_grad_norm(parameters: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale the gradients of ``parameters`` in place so that their joint L2 norm is at most
    ``max_norm``; returns the norm before clipping (parameters without a gradient are skipped)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return torch.tensor(0.0)
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
    torch._foreach_mul_(grads, (max_norm / (total + 1e-6)).clamp_(max=1.0))
    return total
