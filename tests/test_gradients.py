"""learner.gradients.clip_grad_norm against torch's own clip_grad_norm_, bit for bit."""

import pytest
import torch

from pdo.learner.gradients import clip_grad_norm


def _parameters(scale: float, seed: int) -> list[torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    shapes = [(64, 11), (64,), (64, 64), (64,), (3, 64), (3,), (3,)]
    parameters = [torch.zeros(shape, requires_grad=True) for shape in shapes]
    for p in parameters:
        p.grad = torch.randn(p.shape, generator=generator) * scale
    parameters.append(torch.zeros(5, requires_grad=True))  # no gradient: skipped by both
    return parameters


@pytest.mark.parametrize("scale", [1e-4, 0.01, 1.0, 300.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_bits_as_torch(scale, seed):
    ours, theirs = _parameters(scale, seed), _parameters(scale, seed)
    norm = clip_grad_norm(ours, 0.5)
    expected = torch.nn.utils.clip_grad_norm_(theirs, 0.5, foreach=True)
    assert torch.equal(norm, expected)
    for a, b in zip(ours, theirs, strict=True):
        assert (a.grad is None and b.grad is None) or torch.equal(a.grad, b.grad)


def test_the_norm_is_clipped_to_the_bound_and_small_gradients_are_left_alone():
    big = _parameters(300.0, 0)
    clip_grad_norm(big, 0.5)
    after = torch.linalg.vector_norm(torch.cat([p.grad.flatten() for p in big if p.grad is not None]))
    assert after == pytest.approx(0.5, rel=1e-5)
    small = _parameters(1e-4, 0)
    before = [p.grad.clone() for p in small if p.grad is not None]
    clip_grad_norm(small, 0.5)
    assert all(torch.equal(a, p.grad) for a, p in zip(before, [p for p in small if p.grad is not None], strict=True))


def test_no_gradients_at_all():
    assert clip_grad_norm([torch.zeros(3, requires_grad=True)], 0.5).item() == 0.0
