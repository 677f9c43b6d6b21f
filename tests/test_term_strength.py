"""The bandit methods' joint term must act: its actor gradient, next to PPO's, clears the floor of
pdo/algorithms/term_strength.py on the shipped configs (issue 25). Under pooled normalisation it does not."""

import math
from pathlib import Path

import pytest
import torch

from pdo.agent.nets import GaussianPolicy
from pdo.algorithms.diversity import population_kernel, surrogate_det
from pdo.algorithms.term_strength import ratio_floor, term_strength, trained_like
from pdo.api import resolve_config

ROOT = Path(__file__).resolve().parents[1]
#: (config, obs dim, action dim): Hopper-v5 and the dogfight
CONFIGS = [("mujoco/hopper-dvd.yaml", 11, 3), ("mujoco/hopper-dse-ucb.yaml", 11, 3), ("dogfight/dvd.yaml", 38, 4),
           ("dogfight/dse-ucb.yaml", 38, 4), ("dogfight/edo-cs.yaml", 38, 4)]
#: mean-head gains: the init's 0.01 (near copies, offsets ~0.004), then offsets ~0.2 and ~0.37 (the trained-like
#: population of docs/methods/dvd.md, "Gradient ratio")
GAINS = (None, 0.5, 0.75)


def _population(obs_dim, action_dim, ppo, gain, seed=0):
    torch.manual_seed(seed)
    policies = [GaussianPolicy(obs_dim, action_dim, ppo.hidden_sizes, ppo.activation, ppo.init_log_std)
                for _ in range(5)]
    if gain is not None:
        trained_like(policies, gain, seed + 1)
    return policies, torch.randn(256, obs_dim)


def _floor(config):
    ppo, learner = config.learner.ppo, config.learner
    epochs = learner.ppg.epoch_pi if learner.algo == "ppg" else ppo.update_epochs
    return ratio_floor(config.env.num_envs * ppo.num_steps, ppo.minibatch_size, epochs, learner.eval_interval)


def test_the_floor_is_one_over_the_root_of_the_steps_per_round():
    assert ratio_floor(4096, 256, 10, 25) == pytest.approx(1 / math.sqrt(16 * 10 * 25))
    assert ratio_floor(2048, 64, 4, 10) == pytest.approx(1 / math.sqrt(32 * 4 * 10))


def test_the_diversity_norm_equals_autograd_of_the_joint_objective_through_the_actors():
    policies, obs = _population(11, 3, resolve_config(ROOT / "configs/mujoco/hopper-dvd.yaml").learner.ppo, 0.75)
    strength = term_strength(policies, obs, 0.5, 0.99, normalization="per_state", include_std=False)
    means = torch.stack([p(obs)[0].double() for p in policies])
    det = surrogate_det(population_kernel("w2", means=means, stds=torch.ones_like(means), include_std=False,
                                          normalization="per_state"), 0.99)
    for policy, norm in zip(policies, strength.diversity, strict=True):
        grads = torch.autograd.grad(-0.5 * det, list(policy.parameters()), retain_graph=True, allow_unused=True)
        assert norm == pytest.approx(math.sqrt(sum(float(g.square().sum()) for g in grads if g is not None)),
                                     rel=1e-4)


@pytest.mark.parametrize(("name", "obs_dim", "action_dim"), CONFIGS)
def test_the_joint_term_clears_the_floor_on_the_shipped_configs(name, obs_dim, action_dim):
    config = resolve_config(ROOT / "configs" / name)
    div, floor = config.diversity, _floor(config)
    for gain in GAINS:
        policies, obs = _population(obs_dim, action_dim, config.learner.ppo, gain)
        strength = term_strength(policies, obs, 0.5, div.beta, normalization=div.normalization,
                                 include_std=div.include_std, ent_coef=config.learner.ppo.ent_coef)
        assert min(strength.ratios) > floor, (name, gain, strength.mean_offset, strength.ratios, floor)
