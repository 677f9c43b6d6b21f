"""DDES (learner/ddes.py): distances, prior-policy buffer, alpha schedules and the loss term."""

import math

import numpy as np
import pytest
import torch
from torch.distributions import Categorical, Normal, kl_divergence

from pdo.agent.nets import CategoricalPolicy, GaussianPolicy
from pdo.learner.ddes import (
    DistanceBasedAlpha,
    PerformanceBasedAlpha,
    PriorPolicyBuffer,
    categorical_kl,
    ddes_loss,
    gaussian_kl,
    policy_distance,
)


def _jitter(policy: torch.nn.Module, scale: float, seed: int) -> torch.nn.Module:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(scale * torch.randn(p.shape, generator=generator, dtype=p.dtype))
    return policy


def _gaussian(seed: int = 0, dtype=torch.float32) -> GaussianPolicy:
    torch.manual_seed(seed)
    return _jitter(GaussianPolicy(3, 2, hidden_sizes=(8, 8)).to(dtype), 0.3, seed + 100)


def _categorical(seed: int = 0) -> CategoricalPolicy:
    torch.manual_seed(seed)
    return _jitter(CategoricalPolicy(3, 4, hidden_sizes=(8, 8)), 0.5, seed + 100)


def _obs(n: int = 16, dtype=torch.float32) -> torch.Tensor:
    return torch.randn(n, 3, generator=torch.Generator().manual_seed(7), dtype=dtype)


# --------------------------------------------------------------------------- distances by hand


def test_gaussian_kl_of_two_1d_gaussians_by_hand_and_against_torch():
    # KL(N(0,1) || N(1,2^2)) = ln 2 + (1 + 1) / 8 - 1/2 = ln 2 - 1/4
    kl = gaussian_kl(torch.tensor([0.0]), torch.tensor([1.0]), torch.tensor([1.0]), torch.tensor([2.0]))
    assert kl.item() == pytest.approx(math.log(2.0) - 0.25, abs=1e-6)
    assert kl.item() == pytest.approx(kl_divergence(Normal(0.0, 1.0), Normal(1.0, 2.0)).item(), abs=1e-6)
    # the reverse direction: ln(1/2) + (4 + 1) / 2 - 1/2 = 2 - ln 2, so the direction matters
    reverse = gaussian_kl(torch.tensor([1.0]), torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([1.0]))
    assert reverse.item() == pytest.approx(2.0 - math.log(2.0), abs=1e-6)


def test_gaussian_kl_sums_the_action_dimensions():
    mean_p, std_p = torch.tensor([[0.0, 0.5]]), torch.tensor([[1.0, 0.5]])
    mean_q, std_q = torch.tensor([[1.0, 0.5]]), torch.tensor([[2.0, 1.0]])
    # dim 0: ln 2 - 1/4; dim 1: ln 2 + 0.25 / 2 - 1/2 = ln 2 - 3/8
    expected = 2.0 * math.log(2.0) - 0.25 - 0.375
    assert gaussian_kl(mean_p, std_p, mean_q, std_q).shape == (1,)
    assert gaussian_kl(mean_p, std_p, mean_q, std_q).item() == pytest.approx(expected, abs=1e-6)


def test_categorical_kl_by_hand_and_with_a_zero_probability():
    p, q = torch.tensor([0.5, 0.5]), torch.tensor([0.25, 0.75])
    # 0.5 ln 2 + 0.5 ln(2/3)
    expected = 0.5 * math.log(2.0) + 0.5 * math.log(2.0 / 3.0)
    assert categorical_kl(p.log(), q.log()).item() == pytest.approx(expected, abs=1e-6)
    assert categorical_kl(p.log(), q.log()).item() == pytest.approx(
        kl_divergence(Categorical(probs=p), Categorical(probs=q)).item(), abs=1e-6
    )
    # p = (1, 0): the zero-probability action contributes 0, not nan
    one_hot = torch.tensor([0.0, -math.inf])
    assert categorical_kl(one_hot, torch.tensor([0.5, 0.5]).log()).item() == pytest.approx(math.log(2.0), abs=1e-6)


def test_policy_distance_of_gaussian_policies_against_torch_distributions():
    current, prior = _gaussian(0), _gaussian(1)
    obs = _obs()
    with torch.no_grad():
        expected_kl = kl_divergence(current.distribution(obs), prior.distribution(obs)).mean()
        expected_reverse = kl_divergence(prior.distribution(obs), current.distribution(obs)).mean()
        expected_mse = (current(obs)[0] - prior(obs)[0]).square().sum(-1).mean()
    buffer = PriorPolicyBuffer()
    buffer.add(prior, iteration=0)
    torch.testing.assert_close(policy_distance(current, obs, buffer, "kl"), expected_kl.reshape(1))
    torch.testing.assert_close(policy_distance(current, obs, buffer, "reverse_kl"), expected_reverse.reshape(1))
    torch.testing.assert_close(policy_distance(current, obs, buffer, "mse"), expected_mse.reshape(1))
    assert expected_kl.item() > 1e-3  # the policies differ: the test is not comparing zeros
    # to an exact copy of itself the distance is zero
    assert policy_distance(current, obs, [current], "kl").item() == pytest.approx(0.0, abs=1e-6)


def test_policy_distance_of_categorical_policies_against_torch_distributions():
    current, prior = _categorical(0), _categorical(1)
    obs = _obs()
    with torch.no_grad():
        expected = kl_divergence(current.distribution(obs), prior.distribution(obs)).mean()
        expected_mse = (current(obs) - prior(obs)).square().sum(-1).mean()
    torch.testing.assert_close(policy_distance(current, obs, [prior]), expected.reshape(1))
    torch.testing.assert_close(policy_distance(current, obs, [prior], "mse"), expected_mse.reshape(1))
    assert expected.item() > 1e-3


# --------------------------------------------------------------------------- the buffer


def test_buffer_evicts_the_oldest_and_keeps_frozen_copies():
    policy = _gaussian()
    buffer = PriorPolicyBuffer(capacity=3)
    for iteration in range(1, 6):
        with torch.no_grad():
            policy.log_std.fill_(float(iteration))
        buffer.add(policy, iteration, performance=10.0 * iteration)
    assert [p.iteration for p in buffer] == [3, 4, 5]  # 1 and 2 evicted, oldest first
    assert [p.policy.log_std[0].item() for p in buffer] == [3.0, 4.0, 5.0]  # their own weights
    assert buffer.performances() == [30.0, 40.0, 50.0]
    with torch.no_grad():
        policy.log_std.fill_(-7.0)  # the live policy moves on; the copies do not
    assert buffer[-1].policy.log_std[0].item() == 5.0
    assert all(not p.requires_grad for prior in buffer for p in prior.policy.parameters())
    buffer.clear()
    assert len(buffer) == 0 and not buffer


def test_buffer_defaults_and_refresh_interval():
    policy = _gaussian()
    default = PriorPolicyBuffer()
    assert (default.capacity, default.refresh_interval) == (5, 1)
    every_third = PriorPolicyBuffer(capacity=2, refresh_interval=3)
    stored = [every_third.maybe_add(policy, it) for it in range(8)]
    assert stored == [True, False, False, True, False, False, True, False]
    assert [p.iteration for p in every_third] == [3, 6]


# --------------------------------------------------------------------------- alpha schedules


def test_distance_based_alpha_on_a_fixed_sequence():
    scaling = DistanceBasedAlpha(initial=1.0, delta=0.5)
    # 0.2 <= delta: x1.01; 0.5 == delta: x1.01; 0.8 > delta: x0.99; 0.1: x1.01
    expected = [1.01, 1.0201, 1.0201 * 0.99, 1.0201 * 0.99 * 1.01]
    got = [scaling.update(d) for d in (0.2, 0.5, 0.8, 0.1)]
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert scaling.alpha == pytest.approx(1.01999799, rel=1e-9)
    capped = DistanceBasedAlpha(initial=1.0, delta=1.0, max_alpha=1.015)
    assert [capped.update(0.0) for _ in range(3)] == [1.01, 1.015, 1.015]


def test_performance_based_alpha_proactive_and_reactive_by_hand():
    proactive, reactive = PerformanceBasedAlpha("proactive"), PerformanceBasedAlpha("reactive")
    # r = (0, 1/2, 1): proactive -(2r - 1), reactive 1 - r
    np.testing.assert_allclose(proactive.update([10.0, 20.0, 30.0]), [1.0, 0.0, -1.0])
    np.testing.assert_allclose(reactive.update([10.0, 20.0, 30.0]), [1.0, 0.5, 0.0])
    # the order is the buffer's, not sorted
    np.testing.assert_allclose(proactive.update([30.0, 10.0, 20.0]), [-1.0, 1.0, 0.0])
    # the current policy's return widens the range: r = (0, 1/3, 2/3)
    np.testing.assert_allclose(proactive.update([10.0, 20.0, 30.0], current=40.0), [1.0, 1 / 3, -1 / 3])
    # all equal: no ranking, the middle of each range
    np.testing.assert_allclose(proactive.update([5.0, 5.0]), [0.0, 0.0])
    np.testing.assert_allclose(reactive.update([5.0, 5.0]), [0.5, 0.5])


# --------------------------------------------------------------------------- the loss term


def test_ddes_loss_value_and_sign_by_hand():
    current, obs = _gaussian(0), _obs()
    priors = [_gaussian(1), _gaussian(2)]
    distances = policy_distance(current, obs, priors).detach()
    term, reported = ddes_loss(current, obs, priors, 0.3)
    assert term.item() == pytest.approx(-0.3 * distances.mean().item(), rel=1e-6)
    torch.testing.assert_close(reported, distances)
    assert not reported.requires_grad
    per_prior, _ = ddes_loss(current, obs, priors, [1.0, -2.0])
    assert per_prior.item() == pytest.approx(-(1.0 * distances[0] - 2.0 * distances[1]).item() / 2, rel=1e-6)


@pytest.mark.parametrize("alpha", [1.0, -1.0])
def test_a_descent_step_on_the_term_moves_away_from_or_towards_the_prior(alpha):
    current, prior, obs = _gaussian(0), _gaussian(1), _obs()
    before = policy_distance(current, obs, [prior]).item()
    optimizer = torch.optim.SGD(current.parameters(), lr=1e-2)
    term, _ = ddes_loss(current, obs, [prior], alpha)
    term.backward()
    optimizer.step()
    after = policy_distance(current, obs, [prior]).item()
    assert (after > before) if alpha > 0 else (after < before)


@pytest.mark.parametrize("kind", ["kl", "reverse_kl", "mse"])
def test_the_gradient_matches_finite_differences_and_reaches_only_the_current_policy(kind):
    current = _gaussian(0, torch.float64)
    buffer = PriorPolicyBuffer()
    buffer.add(_gaussian(1, torch.float64), 0)
    buffer.add(_gaussian(2, torch.float64), 1)
    obs, alpha = _obs(dtype=torch.float64), [0.7, -0.4]
    term, _ = ddes_loss(current, obs, buffer, alpha, kind)
    term.backward()
    eps = 1e-6
    for param in (current.log_std, current.mean_head.weight, current.trunk[0].weight):
        # "mse" compares the means only: no gradient reaches log_std, and none should
        grad = (torch.zeros_like(param) if param.grad is None else param.grad).view(-1)
        flat = param.data.view(-1)
        for i in range(min(4, flat.numel())):
            saved = flat[i].item()
            with torch.no_grad():
                flat[i] = saved + eps
                up = ddes_loss(current, obs, buffer, alpha, kind)[0].item()
                flat[i] = saved - eps
                down = ddes_loss(current, obs, buffer, alpha, kind)[0].item()
                flat[i] = saved
            assert grad[i].item() == pytest.approx((up - down) / (2 * eps), rel=1e-5, abs=1e-9)
    assert all(p.grad is None for prior in buffer for p in prior.policy.parameters())


def test_the_mean_gradient_matches_the_closed_form():
    # d/dmu of -alpha * mean_s KL(N(mu_s, s^2) || N(mu'_s, s'^2)) = -alpha (mu_s - mu'_s) / (S s'^2)
    mean = torch.tensor([[0.0], [1.0], [3.0]], requires_grad=True)
    std, prior_mean, prior_std = torch.ones(3, 1), torch.tensor([[1.0], [1.0], [1.0]]), torch.full((3, 1), 2.0)
    term = -0.5 * gaussian_kl(mean, std, prior_mean, prior_std).mean()
    term.backward()
    torch.testing.assert_close(mean.grad, -0.5 * (mean.detach() - prior_mean) / (3 * 4.0))


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_refused_with_a_clear_error():
    current, obs = _gaussian(0), _obs()
    buffer = PriorPolicyBuffer()
    with pytest.raises(ValueError, match="no prior policies"):
        ddes_loss(current, obs, buffer, 1.0)
    buffer.add(_gaussian(1), 0)
    with pytest.raises(ValueError, match="one value per prior"):
        ddes_loss(current, obs, buffer, [1.0, 2.0])
    with pytest.raises(ValueError, match="alpha must be finite"):
        ddes_loss(current, obs, buffer, float("nan"))
    with pytest.raises(ValueError, match="unknown distance kind"):
        ddes_loss(current, obs, buffer, 1.0, kind="wasserstein")
    with pytest.raises(ValueError, match="NaN or inf"):
        ddes_loss(current, torch.full((4, 3), float("nan")), buffer, 1.0)
    with pytest.raises(TypeError, match="floating-point"):
        ddes_loss(current, torch.zeros(4, 3, dtype=torch.long), buffer, 1.0)
    with pytest.raises(ValueError, match="non-empty batch"):
        ddes_loss(current, torch.zeros(3), buffer, 1.0)
    with pytest.raises(ValueError, match="same kind"):
        policy_distance(_categorical(0), obs, buffer)
    with pytest.raises(ValueError, match="positive"):
        gaussian_kl(torch.zeros(1), torch.zeros(1), torch.zeros(1), torch.ones(1))


def test_bad_buffer_and_schedule_input_is_refused():
    with pytest.raises(ValueError, match="capacity"):
        PriorPolicyBuffer(capacity=0)
    with pytest.raises(ValueError, match="refresh_interval"):
        PriorPolicyBuffer(refresh_interval=0)
    buffer = PriorPolicyBuffer()
    buffer.add(_gaussian(0), 3)
    with pytest.raises(ValueError, match="not after the newest"):
        buffer.add(_gaussian(0), 3)
    with pytest.raises(ValueError, match="cannot mix"):
        buffer.add(_categorical(0), 4)
    with pytest.raises(ValueError, match="performance must be finite"):
        buffer.add(_gaussian(0), 4, performance=float("inf"))
    with pytest.raises(TypeError, match=r"pdo\.agent\.nets policy"):
        buffer.add(torch.nn.Linear(3, 2), 4)
    with pytest.raises(ValueError, match="without a performance"):
        buffer.performances()
    scaling = DistanceBasedAlpha(initial=1.0, delta=0.1)
    with pytest.raises(ValueError, match="finite"):
        scaling.update(float("nan"))
    with pytest.raises(ValueError, match="negative"):
        scaling.update(-0.5)
    assert scaling.alpha == 1.0  # refused updates leave alpha alone
    with pytest.raises(ValueError, match="grow > 1"):
        DistanceBasedAlpha(initial=1.0, delta=0.1, grow=0.9)
    with pytest.raises(ValueError, match="initial alpha must be positive"):
        DistanceBasedAlpha(initial=0.0, delta=0.1)
    with pytest.raises(ValueError, match="below the initial"):
        DistanceBasedAlpha(initial=1.0, delta=0.1, max_alpha=0.5)
    with pytest.raises(ValueError, match="unknown mode"):
        PerformanceBasedAlpha("greedy")
    with pytest.raises(ValueError, match="non-empty"):
        PerformanceBasedAlpha().update([])
    with pytest.raises(ValueError, match="finite"):
        PerformanceBasedAlpha().update([1.0, float("nan")])
