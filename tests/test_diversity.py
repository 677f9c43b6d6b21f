"""Diversity math against independent computations: scipy, closed forms, torch.linalg, autograd."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import sqrtm
from scipy.spatial.distance import jensenshannon

from pdo.diversity import (
    jsd,
    kernel_matrix_categorical,
    kernel_matrix_gaussian,
    population_kernel,
    surrogate_det,
    surrogate_logdet,
    surrogate_logdet_bound,
    w2_squared,
)
from pdo.nets import GaussianPolicy, population_outputs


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


def test_copied_agent_gives_finite_value_and_gradient():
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
    assert policies[2].mean_head.weight.grad.abs().sum() > 0  # the copy is pushed away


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
