"""Closed-form log-probabilities and entropies equal torch.distributions'."""

import torch

from pdo.nets import CategoricalPolicy, GaussianPolicy, population_outputs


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


def test_a_bounded_log_std_caps_the_noise_and_stops_the_entropy_push():
    policy = GaussianPolicy(3, 2, (8,), init_log_std=0.5, max_log_std=0.0)
    obs, actions = torch.zeros(4, 3), torch.zeros(4, 2)
    _, std = policy(obs)
    assert torch.allclose(std, torch.ones_like(std))  # exp(min(0.5, 0)) = 1
    logprob, entropy = policy.evaluate_actions(obs, actions)
    assert torch.allclose(logprob, torch.distributions.Normal(0.0, 1.0).log_prob(torch.zeros(4, 2)).sum(-1), atol=1e-2)
    (-entropy.mean()).backward()  # an entropy bonus alone
    assert policy.log_std.grad is not None and torch.all(policy.log_std.grad == 0)
    unbounded = GaussianPolicy(3, 2, (8,), init_log_std=0.5)
    (-unbounded.evaluate_actions(obs, actions)[1].mean()).backward()
    assert torch.all(unbounded.log_std.grad < 0)  # it would keep growing
