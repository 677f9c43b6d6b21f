"""PPO building blocks against hand-computed values and numpy."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.agent.normalization import ObservationNormalizer, RewardScaler, RunningMeanStd
from pdo.learner.gae import compute_gae
from pdo.learner.losses import clipped_policy_loss, normalize_advantages, ppg_aux_loss, value_loss


def test_gae_by_hand():
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])
    advantages, returns = compute_gae(rewards, values, dones, torch.tensor([2.0]), gamma=0.5, gae_lambda=0.5)
    # t=2: 3 + 0.5*2 - 1.5 = 2.5; t=1 ends the episode: 2 - 1 = 1; t=0: (1 + 0.5*1 - 0.5) + 0.25*1 = 1.25
    torch.testing.assert_close(advantages, torch.tensor([[1.25], [1.0], [2.5]]))
    torch.testing.assert_close(returns, torch.tensor([[1.75], [2.0], [4.0]]))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), steps=st.integers(1, 12), gamma=st.floats(0.5, 1.0))
def test_gae_with_lambda_one_is_the_bootstrapped_monte_carlo_return(seed, steps, gamma):
    rng = np.random.default_rng(seed)
    rewards, values = rng.normal(size=(steps, 2)), rng.normal(size=(steps, 2))
    dones = (rng.random((steps, 2)) < 0.3).astype(float)
    next_value = rng.normal(size=2)
    _, returns = compute_gae(*(torch.tensor(x) for x in (rewards, values, dones, next_value)), gamma, 1.0)
    expected = np.zeros((steps, 2))
    running = next_value.copy()
    for t in reversed(range(steps)):
        running = rewards[t] + gamma * running * (1 - dones[t])
        expected[t] = running
    np.testing.assert_allclose(returns.numpy(), expected, atol=1e-9)


def test_gae_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="share one"):
        compute_gae(torch.zeros(3, 2), torch.zeros(3, 1), torch.zeros(3, 2), torch.zeros(2), 0.9, 0.9)


def test_clipped_policy_loss_by_hand():
    old = torch.zeros(2)
    new = torch.full((2,), math.log(1.5))
    positive = clipped_policy_loss(new, old, torch.tensor([2.0, 2.0]), clip_coef=0.2)
    assert positive.loss.item() == pytest.approx(-2.4)  # min(1.5*2, 1.2*2)
    assert positive.clip_fraction.item() == 1.0
    negative = clipped_policy_loss(new, old, torch.tensor([-2.0, -2.0]), clip_coef=0.2)
    assert negative.loss.item() == pytest.approx(3.0)  # min(-3, -2.4): the pessimistic bound
    same = clipped_policy_loss(old, old, torch.tensor([1.0, 3.0]), clip_coef=0.2)
    assert same.loss.item() == pytest.approx(-2.0) and same.approx_kl.item() == 0.0
    expected_kl = (1.5 - 1) - math.log(1.5)
    assert positive.approx_kl.item() == pytest.approx(expected_kl)


def test_value_loss_by_hand():
    assert value_loss(torch.tensor([3.0]), torch.tensor([1.0]), torch.tensor([0.0]), 0.5).item() == 4.5
    clipped = value_loss(torch.tensor([1.2]), torch.tensor([1.0]), torch.tensor([3.0]), 0.1).item()
    assert clipped == pytest.approx(0.5 * 1.9**2)
    assert value_loss(torch.tensor([1.2]), torch.tensor([1.0]), torch.tensor([3.0]), None).item() == (
        pytest.approx(0.5 * 1.8**2)
    )


def test_ppg_aux_loss_and_advantage_normalisation():
    loss = ppg_aux_loss(torch.tensor([1.0, 3.0]), torch.tensor([0.0, 1.0]), torch.tensor([0.2, 0.4]), 2.0)
    assert loss.item() == pytest.approx(0.5 * (1 + 4) / 2 + 2.0 * 0.3)
    normalized = normalize_advantages(torch.tensor([1.0, 2.0, 3.0, 6.0]))
    assert normalized.mean().abs().item() < 1e-6
    assert normalized.std(unbiased=False).item() == pytest.approx(1.0, abs=1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), batches=st.lists(st.integers(1, 50), min_size=1, max_size=8))
def test_running_mean_std_matches_numpy(seed, batches):
    rng = np.random.default_rng(seed)
    data = [rng.normal(3.0, 2.0, size=(n, 3)) for n in batches]
    stats = RunningMeanStd((3,))
    for batch in data:
        stats.update(batch)
    everything = np.concatenate(data)
    # the statistics start from a pseudo-count of 1e-4 at mean 0, variance 1: include it exactly
    prior, n = 1e-4, len(everything)
    mean = everything.sum(0) / (prior + n)
    second_moment = (prior * 1.0 + (everything**2).sum(0)) / (prior + n)
    np.testing.assert_allclose(stats.mean, mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stats.var, second_moment - mean**2, rtol=1e-7, atol=1e-9)
    copy = RunningMeanStd((3,))
    copy.load_state_dict(stats.state_dict())
    np.testing.assert_array_equal(copy.mean, stats.mean)


def test_normalisers_clip_scale_and_refuse_bad_state():
    normalizer = ObservationNormalizer((2,), clip=5.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        normalizer(rng.normal(10.0, 0.1, size=(64, 2)), update=True)
    out = normalizer(np.array([[10.0, 10.0], [1e6, -1e6]]))
    assert np.abs(out[0]).max() < 0.5 and (np.abs(out[1]) == 5.0).all()
    scaler = RewardScaler(num_envs=2, gamma=0.99)
    scaled = [scaler(np.array([100.0, 100.0]), np.array([False, False])) for _ in range(200)]
    assert abs(float(scaled[-1][0])) < 10.0
    with pytest.raises(ValueError, match="cannot load"):
        normalizer.stats.load_state_dict({"mean": np.zeros(3), "var": np.ones(3), "count": np.array(1.0)})
    with pytest.raises(ValueError, match="does not match"):
        normalizer.stats.update(np.zeros((4, 3)))
