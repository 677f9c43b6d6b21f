"""One auxiliary phase: the determinant rises, copies are separated, only policies move."""

import gymnasium as gym
import numpy as np
import pytest

from pdo.config import RunConfig
from pdo.diversifier.phase import diversify
from pdo.learner.ppo import PPOLearner
from pdo.learner.state import learner_state


def _config(**diversity):
    return RunConfig(method="pdo", population=2, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
                     learner={"algo": "ppo", "ppo": {"num_steps": 64, "minibatch_size": 32, "hidden_sizes": [16, 16]}},
                     diversity={"epochs": 15, "learning_rate": 0.05, "states_per_batch": 64, "include_std": False,
                                **diversity})


def _agents(config, seeds):
    agents, states = [], []
    for seed in seeds:
        learner = PPOLearner(config, seed)
        rollout = learner.collect_rollout()
        agents.append(learner_state(learner))
        states.append(rollout.raw_obs.reshape(-1, 3))
        learner.close()
    return agents, np.concatenate(states)


@pytest.mark.parametrize("seeds", [(0, 1), (0, 0)], ids=["distinct", "copies"])
def test_a_phase_raises_the_determinant_and_moves_only_policies(seeds):
    config = _config()
    agents, states = _agents(config, seeds)
    env = gym.make("Pendulum-v1")
    result = diversify(config, agents, states, env.observation_space, env.action_space, np.random.default_rng(0))
    assert result.logdets[-1] > result.logdets[0] + 0.5, result.logdets
    for before, after in zip(agents, result.states, strict=True):
        assert set(before) == set(after)
        assert any(not np.array_equal(before[k], after[k]) for k in before if k.startswith("policy."))
        for key in before:
            if not key.startswith("policy."):
                np.testing.assert_array_equal(before[key], after[key])


def test_kernel_must_fit_the_action_space():
    config = _config(kernel="jsd")
    agents, states = _agents(config, (0, 1))
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="does not fit"):
        diversify(config, agents, states, env.observation_space, env.action_space, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least two"):
        diversify(config, agents[:1], states, env.observation_space, env.action_space, np.random.default_rng(0))


def test_a_phase_keeps_a_bounded_log_std_at_or_below_its_bound():
    """max_log_std is a projection after each step (pdo/agent/nets.py): an agent loaded with a log std
    above the bound starts at it, and the phase's Adam steps (include_std: the kernel reads the
    stds) never leave the policies above it."""
    config = RunConfig(method="pdo", population=2, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
                       learner={"algo": "ppo", "ppo": {"num_steps": 64, "minibatch_size": 32, "hidden_sizes": [16],
                                                       "max_log_std": -0.5}},
                       diversity={"epochs": 10, "learning_rate": 0.05, "states_per_batch": 64, "include_std": True})
    agents, states = _agents(config, (0, 1))
    for agent in agents:
        agent["policy.log_std"] = np.full_like(agent["policy.log_std"], -0.4)  # above the bound
    env = gym.make("Pendulum-v1")
    result = diversify(config, agents, states, env.observation_space, env.action_space, np.random.default_rng(0))
    for policy, state in zip(result.policies, result.states, strict=True):
        assert float(policy.log_std.detach().max()) <= -0.5
        assert float(state["policy.log_std"].max()) <= -0.5
