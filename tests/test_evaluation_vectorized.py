"""Evaluation plays its episodes side by side (one forward per step for all of them) and gets the
same episodes, bit for bit, as playing them one after another; episode i starts from seed + i."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import pdo.envs  # noqa: F401  (registers pdo/Dogfight-v0)
from pdo.agent import evaluation
from pdo.agent.evaluation import evaluate_policy
from pdo.agent.normalization import ObservationNormalizer
from pdo.agent.policy import build_policy
from pdo.config import RunConfig

CASES = {  # env id, kwargs, descriptor: short episodes of different lengths where the env allows
    "hopper": ("Hopper-v5", {}, "mean_action"),
    "cartpole": ("CartPole-v1", {}, None),
    "pendulum": ("Pendulum-v1", {}, None),
    "dogfight": ("pdo/Dogfight-v0", {"max_steps": 150, "reward_mode": "eval"}, "dogfight_elevator_roll"),
}


def _setup(case: str, seed: int = 0):
    env_id, kwargs, descriptor = CASES[case]
    config = RunConfig(env={"id": env_id, "kwargs": kwargs, "eval_episodes": 5, "descriptor": descriptor})
    probe = gym.make(env_id, **kwargs)
    torch.manual_seed(seed)
    policy = build_policy(config, probe.observation_space, probe.action_space)
    normalizer = ObservationNormalizer(probe.observation_space.shape)
    rng = np.random.default_rng(seed)  # statistics as a trained learner's would be: not the identity
    normalizer.stats.update(rng.normal(0.0, 2.0, (64, *probe.observation_space.shape)))
    probe.close()
    return config, policy, normalizer


def _same(a, b) -> None:
    assert a.returns == b.returns and a.lengths == b.lengths and a.endings == b.endings
    assert a.fitness == b.fitness
    if a.descriptor is None:
        assert b.descriptor is None
    else:
        assert np.array_equal(a.descriptor, b.descriptor)


@pytest.mark.parametrize("case", sorted(CASES))
def test_together_and_one_after_another_are_the_same_episodes(case):
    config, policy, normalizer = _setup(case)
    together = evaluate_policy(config, policy, normalizer, None, seed=11)
    alone = evaluate_policy(config, policy, normalizer, None, seed=11, wrap=lambda env: env)
    _same(together, alone)
    assert len(together.returns) == 5
    if case in ("hopper", "cartpole"):  # the episodes end at different steps: the live rows change
        assert len(set(together.lengths)) > 1, together.lengths


def test_episode_i_starts_from_seed_plus_i():
    config, policy, normalizer = _setup("hopper")
    five = evaluate_policy(config, policy, normalizer, 5, seed=20)
    later = evaluate_policy(config, policy, normalizer, 5, seed=22)  # its episodes 0-2 are five's 2-4
    # the same starts in other rows: the same number of steps, returns equal to float tolerance
    assert five.lengths[2:] == later.lengths[:3]
    np.testing.assert_allclose(five.returns[2:], later.returns[:3], rtol=1e-5)


def test_more_episodes_than_play_at_once_go_in_groups_of_the_same_width(monkeypatch):
    monkeypatch.setattr(evaluation, "MAX_TOGETHER", 3)
    config, policy, normalizer = _setup("cartpole", seed=3)
    together = evaluate_policy(config, policy, normalizer, 7, seed=0)  # groups of 3, 3 and 1
    alone = evaluate_policy(config, policy, normalizer, 7, seed=0, wrap=lambda env: env)
    _same(together, alone)
    assert len(together.lengths) == 7


def test_envs_are_closed_even_when_an_episode_raises(monkeypatch):
    config, policy, normalizer = _setup("pendulum")
    closed = []

    class Failing(gym.Wrapper):
        def step(self, action):
            raise RuntimeError("the simulator died")

        def close(self):
            closed.append(True)
            super().close()

    real_make = gym.make
    monkeypatch.setattr(evaluation.gym, "make", lambda *a, **k: Failing(real_make(*a, **k)))
    with pytest.raises(RuntimeError, match="the simulator died"):
        evaluate_policy(config, policy, normalizer, 4, seed=0)
    assert len(closed) == 4


def test_episode_counters_average_the_integer_counts_that_every_final_info_holds():
    from pdo.agent.evaluation import episode_counters

    infos = [{"red_lock_count": 3, "blue_lock_count": 10, "red_locks_blue": True, "range_m": 5.0, "x_count": 1.5},
             {"red_lock_count": 0, "blue_lock_count": 4, "red_locks_blue": False, "range_m": 2.0, "x_count": 2.5,
              "only_here_count": 7}]
    assert episode_counters(infos) == {"blue_lock_count": 7.0, "red_lock_count": 1.5}
    assert episode_counters([]) == {}
