"""The learner's vector env: step infos dropped (training reads none), everything else as the plain
vector env gives it, including the final observation of a truncated episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import pdo.envs  # noqa: F401  (registers pdo/Dogfight-v0)
from pdo.config import RunConfig
from pdo.learner.ppo import make_vector_env


def _plain(config: RunConfig, n: int) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv([lambda: gym.make(config.env.id, **config.env.kwargs) for _ in range(n)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def test_the_learners_vector_env_is_the_plain_one_without_step_infos():
    config = RunConfig(env={"id": "pdo/Dogfight-v0", "kwargs": {"max_steps": 40}, "num_envs": 3})
    ours, plain = make_vector_env(config, 3, seed=0), _plain(config, 3)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (100, 3, 4))
    a, _ = ours.reset(seed=5)
    b, info_b = plain.reset(seed=5)
    assert np.array_equal(a, b)
    truncations = 0
    for action in actions:
        a, ra, ta, ua, info_a = ours.step(action)
        b, rb, tb, ub, info_b = plain.step(action)
        assert np.array_equal(a, b) and np.array_equal(ra, rb) and np.array_equal(ta, tb) and np.array_equal(ua, ub)
        if not (ta | ua).any():  # (an autoreset step carries the new episode's reset info)
            assert "range_m" in info_b and "range_m" not in info_a  # the plain one merges every step's infos
        if ua.any():  # a time-limit ending: its final observation is there, as the bootstrap needs it
            truncations += 1
            for i in np.flatnonzero(ua):
                assert np.array_equal(info_a["final_obs"][i], info_b["final_obs"][i])
    assert truncations >= 2
    ours.close()
    plain.close()
