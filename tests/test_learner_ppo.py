"""The PPO learner learns: a short seeded CartPole run must clearly beat the untrained policy."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from pdo.config import RunConfig
from pdo.learner.ppo import GRAD_NORMS, PPOLearner


def _config(**ppo):
    return RunConfig(
        method="ppo", population=1,
        env={"id": "CartPole-v1", "num_envs": 4, "eval_episodes": 5},
        learner={"algo": "ppo", "ppo": {"num_steps": 128, "minibatch_size": 128, "update_epochs": 4,
                                        "ent_coef": 0.01, "learning_rate": 2.5e-4, **ppo}},
        budget={"env_steps_per_learner": 30_000},
    )


def test_ppo_improves_clearly_on_cartpole():
    torch.set_num_threads(1)
    learner = PPOLearner(_config(), seed=0)
    before = learner.evaluate().fitness
    returns = []
    while learner.env_steps < 20_000:
        rollout, stats = learner.train_iteration()
        returns += rollout.episode_returns
        assert np.isfinite(list(stats.values())).all()
    after = learner.evaluate().fitness
    learner.close()
    assert after > 150 and after > 5 * before, (before, after)
    assert np.mean(returns[-10:]) > 2 * np.mean(returns[:10])


def test_rollout_shapes_and_bootstrapped_truncation():
    learner = PPOLearner(_config(num_steps=16, minibatch_size=32), seed=1)
    rollout = learner.collect_rollout()
    assert rollout.obs.shape == (16, 4, 4) and rollout.actions.shape == (16, 4)
    assert rollout.raw_obs.shape == (16, 4, 4) and learner.env_steps == 64
    assert torch.isfinite(rollout.advantages).all() and torch.isfinite(rollout.returns).all()
    learner.close()


class _ConstantRewardEnv(gym.Env):
    """Reward 1 at every step, never terminates; a TimeLimit truncates it."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), {}

    def step(self, action):
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), 1.0, False, False, {}


gym.register("pdo-test/ConstantReward-v0", entry_point=_ConstantRewardEnv, max_episode_steps=3)


def test_truncations_are_bootstrapped_exactly_once_and_the_trace_stops_there():
    """Constant reward r = 1, V fixed to c, lambda = 1, episodes truncated every 3 steps.

    Worked by hand: with n the steps left in the episode within the rollout (t included), the
    return at t is r (1 - g^n) / (1 - g) + g^n c in every case: after a truncation the one
    bootstrap is g * V(final obs) = g c; at the rollout's end it is V(next obs) = c. Counting
    V(reset obs) of the next episode as well (the old bug) adds g^n c once more before each
    boundary and lets the trace run on into the next episode."""
    gamma, c, steps = 0.9, 2.0, 8
    config = RunConfig(
        method="ppo", population=1, env={"id": "pdo-test/ConstantReward-v0", "num_envs": 2},
        learner={"algo": "ppo", "ppo": {"num_steps": steps, "minibatch_size": 16, "gamma": gamma,
                                        "gae_lambda": 1.0, "normalize_reward": False}},
    )
    learner = PPOLearner(config, seed=0)
    with torch.no_grad():  # V(s) = c for every s
        for layer in learner.value.net:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.zero_()
                layer.bias.zero_()
        learner.value.net[-1].bias.fill_(c)
    rollout = learner.collect_rollout()
    learner.close()
    # episodes of 3 steps from t = 0: steps 0-2, 3-5, 6-7 (cut by the rollout's end)
    left = [3, 2, 1, 3, 2, 1, 2, 1]
    expected = [(1 - gamma**n) / (1 - gamma) + gamma**n * c for n in left]
    for env in range(2):
        np.testing.assert_allclose(rollout.returns[:, env].numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose(rollout.advantages.numpy(), rollout.returns.numpy() - c, rtol=1e-6)


def _pendulum(**ppo):
    return RunConfig(method="ppo", population=1, env={"id": "Pendulum-v1", "num_envs": 2},
                     learner={"algo": "ppo", "ppo": {"num_steps": 32, "minibatch_size": 16, "update_epochs": 2,
                                                     "hidden_sizes": [16], "ent_coef": 0.01, **ppo}})


def test_measuring_the_gradient_norms_leaves_the_update_bit_identical():
    """The per-iteration gradient norms (torch.autograd.grad on the last minibatch) change no
    parameter, no optimiser slot and no random stream: a learner that skips them trains the same bits.
    The two run one after the other: they share torch's global generator, which each seeds."""
    torch.set_num_threads(1)

    def train(skip: bool):
        learner = PPOLearner(_pendulum(), seed=4)
        if skip:
            learner._grad_norms = lambda batch, value_coef: {}
        stats = [learner.train_iteration()[1] for _ in range(3)]
        learner.close()
        return learner, stats, torch.get_rng_state()

    measured, stats_m, torch_m = train(skip=False)
    skipped, stats_s, torch_s = train(skip=True)
    for m, s in zip(stats_m, stats_s, strict=True):
        assert set(GRAD_NORMS) <= set(m) and not set(GRAD_NORMS) & set(s)
        assert {k: m[k] for k in s} == s
    assert torch.equal(torch_m, torch_s)
    for p_m, p_s in zip(measured._parameters, skipped._parameters, strict=True):
        assert torch.equal(p_m, p_s)
    for slots_m, slots_s in zip(measured.optimizer.state.values(), skipped.optimizer.state.values(), strict=True):
        assert all(torch.equal(slots_m[k], slots_s[k]) for k in slots_m)
    assert measured.rng.bit_generator.state == skipped.rng.bit_generator.state


def test_the_gradient_norms_of_the_loss_terms_match_a_plain_backward_of_each():
    """Against an independent path: ``.backward()`` of each term alone and torch's total norm; the
    entropy term of a Gaussian policy in closed form too: d(-c mean H)/d(log_std_i) = -c, nothing
    else, so its norm is c sqrt(action_dim)."""
    from pdo.learner.losses import clipped_policy_loss, normalize_advantages

    torch.set_num_threads(1)
    ent_coef, vf_coef = 0.03, 0.7
    learner = PPOLearner(_pendulum(ent_coef=ent_coef, vf_coef=vf_coef), seed=2)
    _, stats = learner.train_iteration()
    assert all(np.isfinite(stats[k]) and stats[k] > 0 for k in GRAD_NORMS)
    assert stats["log_std"] == pytest.approx(float(learner.policy.log_std.detach().mean()))
    batch = {key: value[:16] for key, value in learner.collect_rollout().flat().items()}
    norms = learner._grad_norms(batch, vf_coef)
    assert norms["grad_norm_entropy"] == pytest.approx(ent_coef * math.sqrt(1), rel=1e-6)
    logprobs, entropy = learner.policy.evaluate_actions(batch["obs"], batch["actions"])
    pg = clipped_policy_loss(logprobs, batch["logprobs"], normalize_advantages(batch["advantages"]), 0.2, False)
    terms = {"grad_norm_policy": pg.loss, "grad_norm_entropy": -ent_coef * entropy.mean(),
             "grad_norm_value": vf_coef * learner._value_loss(batch)}
    for name, term in terms.items():
        learner.optimizer.zero_grad(set_to_none=True)
        term.backward(retain_graph=True)
        grads = [p.grad for p in learner._parameters if p.grad is not None]
        assert norms[name] == pytest.approx(float(torch.nn.utils.get_total_norm(grads)), rel=1e-5), name
    learner.close()


def test_a_discrete_policy_reports_gradient_norms_and_no_log_std():
    learner = PPOLearner(_config(num_steps=16, minibatch_size=32, update_epochs=1), seed=1)
    _, stats = learner.train_iteration()
    assert "log_std" not in stats and learner.mean_log_std() is None
    assert all(np.isfinite(stats[k]) and stats[k] > 0 for k in GRAD_NORMS)
    learner.close()
