"""Closed-form log-probabilities and entropies equal torch.distributions'; a bounded log std is
projected after the optimiser's step, so its gradient never vanishes at the bound."""

import math

import pytest
import torch

from pdo.agent.nets import CategoricalPolicy, GaussianPolicy, population_outputs, project_log_std_after_steps


def test_gaussian_fast_paths_match_torch_distributions():
    torch.manual_seed(0)
    policy = GaussianPolicy(5, 3, (16,), init_log_std=-0.5)
    with torch.no_grad():
        policy.log_std.copy_(torch.tensor([-1.0, 0.0, 0.7]))
    obs, actions = torch.randn(7, 5), torch.randn(7, 3)
    logp, entropy = policy.evaluate_actions(obs, actions)
    dist = policy.distribution(obs)
    torch.testing.assert_close(logp, dist.log_prob(actions))
    torch.testing.assert_close(entropy, dist.entropy())
    action, sampled_logp = policy.sample(obs)
    torch.testing.assert_close(sampled_logp, dist.log_prob(action))


def test_categorical_fast_paths_match_torch_distributions():
    torch.manual_seed(0)
    policy = CategoricalPolicy(4, 5, (16,))
    obs, actions = torch.randn(9, 4), torch.randint(0, 5, (9,))
    logp, entropy = policy.evaluate_actions(obs, actions)
    dist = policy.distribution(obs)
    torch.testing.assert_close(logp, dist.log_prob(actions))
    torch.testing.assert_close(entropy, dist.entropy())
    action, sampled_logp = policy.sample(obs)
    assert action.shape == (9,)
    torch.testing.assert_close(sampled_logp, dist.log_prob(action))
    torch.testing.assert_close(policy(obs).sum(-1), torch.ones(9))


def test_population_outputs_shapes():
    policies = [GaussianPolicy(4, 2, (8,)) for _ in range(3)]
    means, stds = population_outputs(policies, torch.randn(10, 4))
    assert means.shape == stds.shape == (3, 10, 2)
    means, _ = population_outputs(policies, torch.randn(3, 10, 4))
    assert means.shape == (3, 10, 2)
    probs = population_outputs([CategoricalPolicy(4, 6, (8,)) for _ in range(2)], torch.randn(5, 4))
    assert probs.shape == (2, 5, 6)


def test_policy_kl_matches_torch_distributions():
    from torch.distributions import Categorical, Normal, kl_divergence

    from pdo.learner.ppg import policy_kl

    torch.manual_seed(0)
    m1, m2, s1, s2 = torch.randn(6, 3), torch.randn(6, 3), torch.rand(6, 3) + 0.1, torch.rand(6, 3) + 0.1
    expected = kl_divergence(Normal(m1, s1), Normal(m2, s2)).sum(-1)
    torch.testing.assert_close(policy_kl((m1, s1), (m2, s2), discrete=False), expected)
    p, q = torch.softmax(torch.randn(6, 4), -1), torch.softmax(torch.randn(6, 4), -1)
    torch.testing.assert_close(policy_kl(p, q, discrete=True), kl_divergence(Categorical(p), Categorical(q)))


def _bounded(raw_log_std: float, bound: float = 0.0, action_dim: int = 2) -> GaussianPolicy:
    """A policy whose log-std parameter holds ``raw_log_std`` as such, even above ``bound``: what a
    state saved under the old in-forward clamp holds (0.001-0.002 against a bound of 0)."""
    policy = GaussianPolicy(3, action_dim, (8,), max_log_std=bound)
    with torch.no_grad():
        policy.log_std.fill_(raw_log_std)
    return policy


def test_a_bounded_log_std_starts_at_the_bound_and_keeps_the_noise_there():
    policy = GaussianPolicy(3, 2, (8,), init_log_std=0.5, max_log_std=0.0)
    assert torch.equal(policy.log_std.detach(), torch.zeros(2))  # projected at construction
    obs, actions = torch.zeros(4, 3), torch.zeros(4, 2)
    _, std = policy(obs)
    assert torch.allclose(std, torch.ones_like(std))
    logprob, _ = policy.evaluate_actions(obs, actions)
    assert torch.allclose(logprob, torch.distributions.Normal(0.0, 1.0).log_prob(torch.zeros(4, 2)).sum(-1), atol=1e-2)
    unbounded = GaussianPolicy(3, 2, (8,), init_log_std=0.5)
    assert torch.equal(unbounded.log_std.detach(), torch.full((2,), 0.5))


@pytest.mark.parametrize("above", [0.0, 0.002])
def test_the_log_std_gradient_reaches_the_parameter_at_and_above_the_bound(above):
    """The old forward clamped the log std, whose gradient is zero above the bound: the noise froze.
    Autograd against the closed forms: d(mean entropy)/d(log_std_i) = 1 and
    d(mean log-prob)/d(log_std_i) = mean_n(z_ni^2) - 1, z = (a - mu) exp(-log_std)."""
    torch.manual_seed(0)
    policy = _bounded(above)
    obs, actions = torch.randn(6, 3), torch.randn(6, 2)
    logprob, entropy = policy.evaluate_actions(obs, actions)
    (entropy_grad,) = torch.autograd.grad(entropy.mean(), policy.log_std)
    (logprob_grad,) = torch.autograd.grad(logprob.mean(), policy.log_std)
    torch.testing.assert_close(entropy_grad, torch.ones(2))
    with torch.no_grad():
        mean = policy.deterministic_action(obs)
        z = (actions - mean) * torch.exp(-torch.full((2,), above))
    torch.testing.assert_close(logprob_grad, z.square().mean(0) - 1.0)
    assert torch.all(logprob_grad != 0)
    _, std = policy(obs)
    (std_grad,) = torch.autograd.grad(std.sum(), policy.log_std)  # d exp(s)/ds = exp(s), per state
    torch.testing.assert_close(std_grad, torch.full((2,), 6 * math.exp(above)))


@pytest.mark.parametrize("fused", [False, True])
def test_an_adam_step_pushing_the_log_std_up_ends_at_the_bound(fused):
    for start in (0.0, -0.001, 0.002):
        policy = _bounded(start, bound=0.0)
        optimizer = torch.optim.Adam(policy.parameters(), lr=0.01, fused=fused)
        assert project_log_std_after_steps(optimizer, policy) is not None
        for _ in range(3):
            optimizer.zero_grad()
            (-policy.evaluate_actions(torch.zeros(4, 3), torch.zeros(4, 2))[1].mean()).backward()  # entropy bonus
            assert torch.all(policy.log_std.grad < 0)  # the gradient wants more noise
            optimizer.step()
            assert torch.all(policy.log_std.detach() <= 0.0)
        assert torch.equal(policy.log_std.detach(), torch.zeros(2))


def test_a_step_pushing_the_log_std_down_leaves_the_bound_at_once():
    """The frozen-noise defect: a saved 0.002 against a bound of 0 and a gradient towards less noise.
    Under the old clamp the gradient was zero and the parameter stayed at 0.002 for ever."""
    lr = 0.01
    policy = _bounded(0.002, bound=0.0)
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    project_log_std_after_steps(optimizer, policy)
    obs = torch.randn(5, 3)
    with torch.no_grad():
        actions = policy.deterministic_action(obs)  # at the mean: the log-prob gains from less noise
    optimizer.zero_grad()
    (-policy.evaluate_actions(obs, actions)[0].mean()).backward()
    torch.testing.assert_close(policy.log_std.grad, torch.ones(2))  # -(0 - 1): closed form at z = 0
    optimizer.step()
    # Adam's first step moves each coordinate by lr (sign of the gradient) against it
    torch.testing.assert_close(policy.log_std.detach(), torch.full((2,), 0.002 - lr))
    assert torch.all(policy.log_std.detach() < 0.0)


def test_the_projection_registers_only_where_it_has_a_bounded_log_std_to_project():
    bounded, unbounded, categorical = _bounded(0.0), GaussianPolicy(3, 2, (8,)), CategoricalPolicy(3, 4, (8,))
    assert project_log_std_after_steps(torch.optim.Adam(unbounded.parameters()), unbounded) is None
    assert project_log_std_after_steps(torch.optim.Adam(categorical.parameters()), categorical) is None
    only_trunk = torch.optim.Adam(bounded.trunk.parameters())
    assert project_log_std_after_steps(only_trunk, bounded) is None
    wrapper = torch.nn.ModuleList([bounded])  # found inside modules too
    optimizer = torch.optim.Adam(wrapper.parameters(), lr=0.1)
    assert project_log_std_after_steps(optimizer, wrapper) is not None
    with torch.no_grad():
        bounded.log_std.fill_(0.3)
    optimizer.load_state_dict(optimizer.state_dict())  # the hook is not part of the state
    optimizer.step()  # no gradients: nothing moves but the projection
    assert torch.equal(bounded.log_std.detach(), torch.zeros(2))


def test_a_state_dependent_std_starts_at_the_shared_one_and_every_part_of_it_trains():
    """``state_std_range``: log std = shared + c tanh(head(features)), the head zero at the start."""
    torch.manual_seed(0)
    policy = GaussianPolicy(5, 3, (16, 16), init_log_std=-0.5, max_log_std=0.0, state_std_range=1.5)
    obs, actions = torch.randn(11, 5), torch.randn(11, 3)
    torch.testing.assert_close(policy.log_std_at(obs), torch.full((11, 3), -0.5))  # the same noise at the start
    with torch.no_grad():  # a trained head: the noise differs between states
        policy.std_head.weight.normal_(0, 1.0)
    log_std = policy.log_std_at(obs)
    assert log_std.std(0).min() > 0.05 and (log_std - policy.log_std).abs().max() <= 1.5
    # closed forms against torch.distributions, with a std per state (an independent computation)
    logp, entropy = policy.evaluate_actions(obs, actions)
    reference = torch.distributions.Independent(torch.distributions.Normal(policy(obs)[0], log_std.exp()), 1)
    torch.testing.assert_close(logp, reference.log_prob(actions))
    torch.testing.assert_close(entropy, reference.entropy())
    action, sampled = policy.sample(obs)
    torch.testing.assert_close(sampled, reference.log_prob(action))
    # the gradient of the log-likelihood reaches the shared log std, the head's weights and its bias
    logp.sum().backward()
    for tensor in (policy.log_std, policy.std_head.weight, policy.std_head.bias):
        assert tensor.grad is not None and tensor.grad.abs().sum() > 0
    fresh = GaussianPolicy(5, 3, (16, 16), init_log_std=-0.5, state_std_range=1.5)
    fresh.evaluate_actions(obs, actions)[0].sum().backward()
    assert fresh.std_head.weight.grad.abs().sum() > 0  # a zero-initialised head moves from its first step
    assert GaussianPolicy(5, 3, (16,)).std_head is None  # off by default: the paper's state-independent noise
