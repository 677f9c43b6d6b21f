"""Diversity math against independent computations: scipy, closed forms, torch.linalg, autograd."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import sqrtm
from scipy.spatial.distance import jensenshannon

from pdo.agent.nets import GaussianPolicy, population_outputs
from pdo.algorithms.diversity import (
    jsd,
    kernel_matrix_categorical,
    kernel_matrix_gaussian,
    population_kernel,
    surrogate_det,
    surrogate_logdet,
    surrogate_logdet_bound,
    surrogate_objective,
    w2_squared,
)
from pdo.config import RunConfig
from pdo.diversifier.phase import diversify
from pdo.learner.ppo import PPOLearner
from pdo.learner.state import learner_state


def _simplex(rng, *shape):
    x = rng.gamma(1.0, size=shape)
    return x / x.sum(-1, keepdims=True)


# ---------------------------------------------------------------- JSD


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), actions=st.integers(2, 7), batch=st.integers(1, 5))
def test_jsd_matches_scipy(seed, actions, batch):
    rng = np.random.default_rng(seed)
    p, q = _simplex(rng, batch, actions), _simplex(rng, batch, actions)
    ours = jsd(torch.tensor(p), torch.tensor(q)).numpy()
    reference = np.array([jensenshannon(p[i], q[i]) ** 2 for i in range(batch)])  # scipy: sqrt, base e
    np.testing.assert_allclose(ours, reference, rtol=1e-9, atol=1e-12)
    assert (ours >= -1e-15).all() and (ours <= math.log(2) + 1e-12).all()


def test_jsd_with_zero_probabilities_is_finite_with_finite_gradient():
    p = torch.tensor([1.0, 0.0, 0.0], requires_grad=True)
    q = torch.tensor([0.0, 0.5, 0.5], requires_grad=True)
    value = jsd(p, q)
    assert value.item() == pytest.approx(math.log(2))  # disjoint supports: the maximum
    value.backward()
    assert torch.isfinite(p.grad).all() and torch.isfinite(q.grad).all()
    assert jsd(p, p).item() == 0.0


# ---------------------------------------------------------------- 2-Wasserstein


def _w2_general(m1, s1, m2, s2):
    """Paper eq. (wd2): ||m1-m2||^2 + tr(S1 + S2 - 2 (S1^1/2 S2 S1^1/2)^1/2), full matrices."""
    cov1, cov2 = np.diag(s1**2), np.diag(s2**2)
    root1 = sqrtm(cov1)
    cross = sqrtm(root1 @ cov2 @ root1)
    return float(np.sum((m1 - m2) ** 2) + np.trace(cov1 + cov2 - 2 * np.real(cross)))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), dim=st.integers(1, 6))
def test_w2_squared_matches_general_closed_form(seed, dim):
    rng = np.random.default_rng(seed)
    m1, m2 = rng.normal(size=dim), rng.normal(size=dim)
    s1, s2 = rng.uniform(0.05, 3, size=dim), rng.uniform(0.05, 3, size=dim)
    ours = w2_squared(*(torch.tensor(x) for x in (m1, s1, m2, s2))).item()
    assert ours == pytest.approx(_w2_general(m1, s1, m2, s2), rel=1e-6, abs=1e-9)
    means_only = w2_squared(*(torch.tensor(x) for x in (m1, s1, m2, s2)), include_std=False).item()
    assert means_only == pytest.approx(float(np.sum((m1 - m2) ** 2)))


# ---------------------------------------------------------------- kernels


def _gaussian_kernel_loop(means, stds, include_std):
    """Loop version of the documented formula, in numpy."""
    m, s, a = means.shape
    variance = means.reshape(-1, a).var(axis=0) + (stds.reshape(-1, a) ** 2).mean(axis=0)
    variance = np.maximum(variance, 1e-8)
    kernel = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            values = []
            for t in range(s):
                d = (means[i, t] - means[j, t]) ** 2
                if include_std:
                    d = d + (stds[i, t] - stds[j, t]) ** 2
                values.append(math.exp(-np.sum(d / variance) / (2 * a)))
            kernel[i, j] = np.mean(values)
    return kernel


def test_categorical_kernel_matches_scipy_loop():
    rng = np.random.default_rng(0)
    probs = _simplex(rng, 4, 6, 3)
    ours = kernel_matrix_categorical(torch.tensor(probs)).numpy()
    reference = np.array(
        [[np.mean([1 - jensenshannon(probs[i, t], probs[j, t]) ** 2 / math.log(2) for t in range(6)])
          for j in range(4)] for i in range(4)]
    )
    np.testing.assert_allclose(ours, reference, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    m=st.integers(1, 6),
    s=st.integers(1, 8),
    a=st.integers(1, 4),
    include_std=st.booleans(),
)
def test_gaussian_kernel_properties_and_loop_equivalence(seed, m, s, a, include_std):
    rng = np.random.default_rng(seed)
    means, stds = rng.normal(size=(m, s, a)), rng.uniform(0.1, 2.0, size=(m, s, a))
    kernel = kernel_matrix_gaussian(torch.tensor(means), torch.tensor(stds), include_std).numpy()
    np.testing.assert_allclose(kernel, _gaussian_kernel_loop(means, stds, include_std), atol=1e-10)
    np.testing.assert_array_equal(kernel, kernel.T)
    np.testing.assert_array_equal(np.diag(kernel), np.ones(m))
    assert (kernel >= 0).all() and (kernel <= 1).all()
    assert np.linalg.eigvalsh(kernel).min() > -1e-9  # PSD


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), include_std=st.booleans(),
       scale=arrays(np.float64, 3, elements=st.floats(1e-2, 1e2)))
def test_gaussian_kernel_is_invariant_to_rescaling_the_action_space(seed, include_std, scale):
    rng = np.random.default_rng(seed)
    means, stds = rng.normal(size=(4, 5, 3)), rng.uniform(0.1, 2.0, size=(4, 5, 3))
    base = kernel_matrix_gaussian(torch.tensor(means), torch.tensor(stds), include_std)
    scaled = kernel_matrix_gaussian(torch.tensor(means * scale), torch.tensor(stds * scale), include_std)
    torch.testing.assert_close(base, scaled, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("include_std", [True, False])
def test_identical_policies_have_similarity_one_without_nan(include_std):
    # constant, identical and deterministic: the variance normaliser is zero
    means = torch.zeros(3, 4, 2, dtype=torch.float64, requires_grad=True)
    stds = torch.zeros(3, 4, 2, dtype=torch.float64)
    kernel = kernel_matrix_gaussian(means, stds, include_std)
    assert torch.equal(kernel, torch.ones(3, 3, dtype=torch.float64))
    surrogate_logdet(kernel, 0.99).backward()
    assert torch.isfinite(means.grad).all()


def test_a_tiny_change_to_an_identical_population_stays_similar():
    """The yardstick includes the policies' own noise, not only the spread of their means."""
    means, stds = torch.zeros(3, 8, 2, dtype=torch.float64), torch.ones(3, 8, 2, dtype=torch.float64)
    means[1] += 1e-3
    kernel = kernel_matrix_gaussian(means, stds, include_std=False)
    assert kernel.min() > 0.999


def test_kernel_dispatch_and_bad_shapes():
    probs = torch.full((2, 3, 4), 0.25)
    assert torch.equal(population_kernel("jsd", probs=probs), torch.ones(2, 2))
    with pytest.raises(ValueError, match="unknown kernel"):
        population_kernel("cosine", probs=probs)
    with pytest.raises(ValueError, match="needs action means"):
        population_kernel("w2", means=probs)
    with pytest.raises(ValueError, match=r"\(M, S, A\)"):
        kernel_matrix_categorical(torch.ones(3, 4))
    with pytest.raises(ValueError, match="must equal means shape"):
        kernel_matrix_gaussian(torch.ones(2, 3, 4), torch.ones(2, 3, 5))


def _t(x):
    return torch.tensor(x, dtype=torch.float64)


def _off_diagonal(kernel):
    k = kernel.numpy()
    return np.array([k[0, 1], k[0, 2], k[1, 2]]) if k.shape[0] == 3 else np.array([k[0, 1]])


@pytest.mark.parametrize("include_std", [False, True])
def test_pooled_kernel_hand_worked(include_std):
    # M = 2, S = 2, A = 2; dim 0 means 0 vs 1, dim 1 means equal; policy 1's std is 2 in dim 1.
    # v_0 = Var{0,0,1,1} + E[std^2] = 0.25 + 1 = 1.25; v_1 = 0 + (1+1+4+4)/4 = 2.5
    means = _t([[[0, 0], [0, 0]], [[1, 0], [1, 0]]])
    stds = _t([[[1, 1], [1, 1]], [[1, 2], [1, 2]]])
    kernel = kernel_matrix_gaussian(means, stds, include_std, normalization="pooled")
    exponent = (1 / 1.25 + (1 / 2.5 if include_std else 0)) / 4  # 0.3 / 0.2
    np.testing.assert_allclose(_off_diagonal(kernel), [math.exp(-exponent)], rtol=1e-12)
    # M = 3: dim 0 means 0, 1, 2 at both states, dim 1 means 0; dim 1 stds 1, 1, 2.
    # v_0 = 2/3 + 1 = 5/3; v_1 = 0 + 2 = 2; exponent (i-j)^2 * 3/20 (+ dstd^2 / 2 / 4)
    means = _t([[[k, 0], [k, 0]] for k in (0, 1, 2)])
    stds = _t([[[1, s], [1, s]] for s in (1, 1, 2)])
    kernel = kernel_matrix_gaussian(means, stds, include_std, normalization="pooled")
    expected = [0.15, 0.725, 0.275] if include_std else [0.15, 0.6, 0.15]
    np.testing.assert_allclose(_off_diagonal(kernel), np.exp(-np.array(expected)), rtol=1e-12)


@pytest.mark.parametrize("include_std", [False, True])
def test_per_state_kernel_two_policies_are_exp_minus_one_apart_however_close(include_std):
    """For M = 2 the unbiased variance is d^2 / 2, so each dim contributes d^2 / (d^2 + 2e-8)."""
    a = _t([[[0.0, 0.0], [5.0, -2.0]]])
    for size in (1e3, 1.0, 0.1):
        b = a + size * _t([[[1.0, -3.0], [0.5, 2.0]]])
        stds = torch.ones(2, 2, 2, dtype=torch.float64)
        kernel = kernel_matrix_gaussian(torch.cat([a, b]), stds, include_std, normalization="per_state")
        assert kernel[0, 1].item() == pytest.approx(math.exp(-1), rel=1e-5)  # the size does not matter
    # at d = 1e-4 the 1e-8 shows: d^2 / (d^2 + 2e-8) = 1/3 (a biased variance would give 1.6)
    b = a + 1e-4
    kernel = kernel_matrix_gaussian(torch.cat([a, b]), torch.ones(2, 2, 2, dtype=torch.float64), include_std,
                                    normalization="per_state")
    assert kernel[0, 1].item() == pytest.approx(math.exp(-1 / 3), rel=1e-9)
    # one action dim equal across the policies: it contributes 0, the other 1, mean over dims 1/2;
    # with the std term a std difference in that dim counts like a mean difference
    means = _t([[[0, 0], [0, 0]], [[1, 0], [1, 0]]])
    stds = _t([[[1, 1], [1, 1]], [[1, 2], [1, 2]]])
    kernel = kernel_matrix_gaussian(means, stds, include_std, normalization="per_state")
    ratio = 1 / (1 + 2e-8)  # d^2 / (2 (d^2/2 + 1e-8)) with d = 1
    expected = math.exp(-ratio) if include_std else math.exp(-ratio / 2)
    assert kernel[0, 1].item() == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("include_std", [False, True])
def test_per_state_kernel_hand_worked_three_policies(include_std):
    # state 0: dim 0 means 0, 1, 2 (var 1), dim 1 means 0, 0, 3 (var 3), dim 1 stds 1, 2, 3 (var 1);
    # state 1: dim 0 means all 1 (var 0: only the 1e-8), dim 1 means -1, 1, 0 (var 1)
    means = _t([[[0, 0], [1, -1]], [[1, 0], [1, 1]], [[2, 3], [1, 0]]])
    stds = _t([[[1, 1], [1, 1]], [[1, 2], [1, 1]], [[1, 3], [1, 1]]])
    kernel = kernel_matrix_gaussian(means, stds, include_std, normalization="per_state")
    # exponent = mean over dims of d^2 / (2 v), pairs (0,1), (0,2), (1,2)
    if include_std:  # state 0, dim 1: v = 3 + 1 = 4, d^2 = 0+1, 9+4, 9+1
        state0 = [(0.5 + 1 / 8) / 2, (2 + 13 / 8) / 2, (0.5 + 10 / 8) / 2]
    else:
        state0 = [(0.5 + 0) / 2, (2 + 1.5) / 2, (0.5 + 1.5) / 2]
    state1 = [(0 + 2) / 2, (0 + 0.5) / 2, (0 + 0.5) / 2]
    expected = (np.exp(-np.array(state0)) + np.exp(-np.array(state1))) / 2
    np.testing.assert_allclose(_off_diagonal(kernel), expected, rtol=1e-7)  # the 1e-8 moves it ~1e-8


def _public_wd2_loop(means, stds, include_std):
    """The authors' DSE.wd2 + forward for kernel 'wd' (alpha = 1 with the std term), as loops."""
    m, s, a = means.shape
    kernel = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            per_state = []
            for t in range(s):
                exponents = []
                for d in range(a):
                    d2 = (means[i, t, d] - means[j, t, d]) ** 2
                    l2 = np.var(means[:, t, d], ddof=1) + 1e-8
                    if include_std:
                        d2 += (stds[i, t, d] - stds[j, t, d]) ** 2
                        l2 += np.var(stds[:, t, d], ddof=1)
                    exponents.append(d2 / (2 * l2))
                per_state.append(math.exp(-np.mean(exponents)))
            kernel[i, j] = np.mean(per_state)
    return kernel


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 6), s=st.integers(1, 6), a=st.integers(1, 4),
       include_std=st.booleans())
def test_per_state_kernel_matches_the_public_code_and_is_a_kernel(seed, m, s, a, include_std):
    rng = np.random.default_rng(seed)
    means, stds = rng.normal(size=(m, s, a)), rng.uniform(0.1, 2.0, size=(m, s, a))
    kernel = kernel_matrix_gaussian(torch.tensor(means), torch.tensor(stds), include_std, normalization="per_state")
    np.testing.assert_allclose(kernel.numpy(), _public_wd2_loop(means, stds, include_std), atol=1e-10)
    np.testing.assert_array_equal(np.diag(kernel.numpy()), np.ones(m))
    assert np.linalg.eigvalsh(kernel.numpy()).min() > -1e-9  # PSD


def test_per_state_is_blind_to_the_scale_of_the_offsets_and_pooled_is_not():
    rng = np.random.default_rng(3)
    centre, offsets = rng.normal(size=(1, 6, 3)), rng.normal(size=(4, 6, 3))
    scale = rng.uniform(0.1, 100.0, size=(1, 6, 1))  # a different factor at each state
    stds = torch.ones(4, 6, 3, dtype=torch.float64)

    def kernel(normalization, factor):
        return kernel_matrix_gaussian(torch.tensor(centre + factor * offsets), stds, False, normalization)

    torch.testing.assert_close(kernel("per_state", 1.0), kernel("per_state", scale), rtol=1e-6, atol=1e-9)
    assert (kernel("pooled", 10.0) < kernel("pooled", 1.0) - 0.05).any()  # pooled: farther apart, less similar


def test_per_state_single_policy_is_finite():
    means = torch.randn(1, 4, 2, dtype=torch.float64, requires_grad=True)
    kernel = kernel_matrix_gaussian(means, torch.ones(1, 4, 2, dtype=torch.float64), normalization="per_state")
    assert torch.equal(kernel, torch.ones(1, 1, dtype=torch.float64))
    kernel.sum().backward()
    assert torch.isfinite(means.grad).all()


def test_unknown_normalization_and_objective_are_rejected():
    means = torch.ones(2, 3, 4)
    with pytest.raises(ValueError, match="unknown normalization 'per-state'"):
        kernel_matrix_gaussian(means, means, normalization="per-state")
    with pytest.raises(ValueError, match="unknown normalization"):
        population_kernel("w2", means=means, stds=means, normalization="global")
    with pytest.raises(ValueError, match="unknown objective"):
        surrogate_objective("trace", torch.eye(2), 0.5)


def test_surrogate_objective_dispatches_det_and_logdet():
    kernel = torch.tensor([[1.0, 0.3], [0.3, 1.0]], dtype=torch.float64)
    assert surrogate_objective("det", kernel, 0.9).item() == pytest.approx(surrogate_det(kernel, 0.9).item())
    assert surrogate_objective("logdet", kernel, 0.9).item() == pytest.approx(surrogate_logdet(kernel, 0.9).item())
    assert surrogate_objective("det", kernel, 0.9).item() == pytest.approx(1 - (0.9 * 0.3) ** 2)


# ---------------------------------------------------------------- surrogate determinant


def _random_correlation(rng, m, rank=None):
    factor = rng.normal(size=(m, rank or m))
    gram = factor @ factor.T
    d = np.sqrt(np.diag(gram))
    return np.clip(gram / np.outer(d, d), -1, 1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 12), beta=st.floats(0.01, 0.999),
       rank=st.integers(1, 12))
def test_surrogate_logdet_matches_linalg_and_respects_the_lemma(seed, m, beta, rank):
    rng = np.random.default_rng(seed)
    kernel = torch.tensor(_random_correlation(rng, m, min(rank, m)))
    ours = surrogate_logdet(kernel, beta)
    surrogate = beta * kernel + (1 - beta) * torch.eye(m, dtype=kernel.dtype)
    reference = torch.linalg.slogdet(surrogate)[1]
    assert ours.item() == pytest.approx(reference.item(), abs=1e-9)
    assert ours.item() >= surrogate_logdet_bound(m, beta)
    assert surrogate_det(kernel, beta).item() == pytest.approx(torch.linalg.det(surrogate).item(), rel=1e-9)


def test_bound_is_reached_by_an_identical_population():
    for m, beta in [(1, 0.5), (5, 0.99), (20, 0.9)]:
        value = surrogate_logdet(torch.ones(m, m, dtype=torch.float64), beta).item()
        assert value == pytest.approx(surrogate_logdet_bound(m, beta), abs=1e-12)
        single = surrogate_logdet(torch.ones(m, m), beta).item()  # float32: within its precision
        assert single == pytest.approx(surrogate_logdet_bound(m, beta), rel=1e-6)
        closed = (1 - beta + m * beta) * (1 - beta) ** (m - 1)
        assert math.exp(surrogate_logdet_bound(m, beta)) == pytest.approx(closed)


def test_gradient_equals_autograd_of_the_plain_determinant_through_policies():
    torch.manual_seed(0)
    policies = [GaussianPolicy(5, 2, (16, 16)).double() for _ in range(4)]
    obs = torch.randn(32, 5, dtype=torch.float64)
    beta = 0.9

    def kernel():
        means, stds = population_outputs(policies, obs)
        return kernel_matrix_gaussian(means, stds)

    params = [p for policy in policies for p in policy.parameters()]
    ours = torch.autograd.grad(surrogate_det(kernel(), beta), params)
    k = kernel()
    plain = torch.linalg.det(beta * k + (1 - beta) * torch.eye(4, dtype=k.dtype))
    reference = torch.autograd.grad(plain, params)
    for a, b in zip(ours, reference, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-7, atol=1e-12)
    assert any(g.abs().sum() > 0 for g in ours)


def test_copied_agent_gives_finite_value_and_a_gradient_that_cannot_separate_it():
    torch.manual_seed(1)
    policies = [GaussianPolicy(3, 2, (8,)).double() for _ in range(3)]
    policies[2].load_state_dict(policies[0].state_dict())  # PBT exploitation copies weights
    obs = torch.randn(16, 3, dtype=torch.float64)
    means, stds = population_outputs(policies, obs)
    kernel = kernel_matrix_gaussian(means, stds)
    assert torch.linalg.matrix_rank(kernel) < 3  # the plain determinant is zero
    value = surrogate_logdet(kernel, 0.99)
    value.backward()
    assert torch.isfinite(value)
    for p in policies[2].parameters():
        assert torch.isfinite(p.grad).all()
    # the copy's gradient is its twin's: the pair moves together, which is why the phase jitters copies
    for copy, twin in zip(policies[2].parameters(), policies[0].parameters(), strict=True):
        torch.testing.assert_close(copy.grad, twin.grad, rtol=0, atol=1e-12)


def _phase_config(learning_rate):
    return RunConfig(
        method="pdo", population=2, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": "ppo", "ppo": {"num_steps": 64, "minibatch_size": 32, "hidden_sizes": [16, 16]}},
        # pooled explicitly: the property under test is the default kernel's, whatever the default becomes
        diversity={"epochs": 10, "learning_rate": learning_rate, "states_per_batch": 64, "include_std": False,
                   "normalization": "pooled"},
    )


def _mean_action_gap(result, states):
    with torch.no_grad():
        a, b = (p(torch.as_tensor(n(states)))[0] for p, n in zip(result.policies, result.normalizers, strict=True))
    return float((a - b).square().mean().sqrt())


def test_a_phase_separates_two_copies_beyond_the_copy_jitter():
    """Two identical agents: the jitter alone separates them a little; the phase must do far more.

    The same rng seed gives the same jitter in both runs; a learning rate of 1e-12 (the config
    needs > 0) leaves only the jitter. Fails if the optimiser does not step or the sign flips.
    """
    config = _phase_config(1e-3)
    learner = PPOLearner(config, 0)
    states = learner.collect_rollout().raw_obs.reshape(-1, 3)
    agent = learner_state(learner)
    learner.close()
    env = gym.make("Pendulum-v1")

    def gap(learning_rate):
        result = diversify(_phase_config(learning_rate), [agent, dict(agent)], states, env.observation_space,
                           env.action_space, np.random.default_rng(0))
        return _mean_action_gap(result, states)

    jitter, phase = gap(1e-12), gap(1e-3)
    assert jitter > 0  # the copies were told apart
    assert phase > 10 * jitter, (phase, jitter)  # measured: 0.09 against 0.003


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 8))
def test_logdet_is_invariant_to_permuting_the_population(seed, m):
    rng = np.random.default_rng(seed)
    kernel = torch.tensor(_random_correlation(rng, m))
    perm = torch.tensor(rng.permutation(m))
    a = surrogate_logdet(kernel, 0.95)
    b = surrogate_logdet(kernel[perm][:, perm], 0.95)
    assert a.item() == pytest.approx(b.item(), abs=1e-9)


@pytest.mark.parametrize("beta", [0.0, 1.0, -0.1, 1.5, float("nan"), True])
def test_beta_outside_the_open_unit_interval_is_rejected(beta):
    with pytest.raises(ValueError, match="beta"):
        surrogate_logdet(torch.eye(3), beta)


@pytest.mark.parametrize("kernel", [torch.ones(2, 3), torch.ones(3), torch.ones(0, 0), torch.ones(2, 2, 2)])
def test_non_square_kernel_is_rejected(kernel):
    with pytest.raises(ValueError, match="square"):
        surrogate_logdet(kernel, 0.5)


def test_non_finite_or_indefinite_kernel_is_rejected():
    with pytest.raises(ValueError, match="NaN"):
        surrogate_logdet(torch.tensor([[1.0, float("nan")], [float("nan"), 1.0]]), 0.5)
    with pytest.raises(ValueError, match="positive definite"):
        surrogate_logdet(torch.tensor([[1.0, -5.0], [-5.0, 1.0]]), 0.9)
