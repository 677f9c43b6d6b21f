"""The PPO learner learns: a short seeded CartPole run must clearly beat the untrained policy."""

import numpy as np
import torch

from pdo.config import RunConfig
from pdo.learner.ppo import PPOLearner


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
