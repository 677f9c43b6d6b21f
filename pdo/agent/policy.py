"""The acting half of an agent from its config and a saved state: the policy network (Gaussian or
categorical, pdo/agent/nets.py) and its observation statistics. The learners build theirs here, the
diversity phase and `pdo evaluate` load an archived agent's policy part here."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from pdo.config import RunConfig

from .layout import OBS_NORM, POLICY, STATISTICS, key, section
from .nets import CategoricalPolicy, GaussianPolicy
from .normalization import ObservationNormalizer


def build_policy(config: RunConfig, obs_space: gym.Space, action_space: gym.Space, aux_value: bool = False):
    ppo = config.learner.ppo
    obs_dim = int(np.prod(obs_space.shape))
    if isinstance(action_space, gym.spaces.Discrete):
        return CategoricalPolicy(obs_dim, int(action_space.n), ppo.hidden_sizes, ppo.activation, aux_value)
    action_dim = int(np.prod(action_space.shape))
    return GaussianPolicy(obs_dim, action_dim, ppo.hidden_sizes, ppo.activation, ppo.init_log_std, aux_value,
                          ppo.max_log_std, ppo.state_std_range)


def policy_from_state(config: RunConfig, state: dict[str, np.ndarray], obs_space, action_space):
    policy = build_policy(config, obs_space, action_space, aux_value=config.learner.phasic)
    weights = {k: torch.as_tensor(v) for k, v in section(state, POLICY).items()}
    policy.load_state_dict(weights)
    if hasattr(policy, "project_log_std_"):  # an older agent may sit above max_log_std (pdo/agent/nets.py)
        policy.project_log_std_()
    normalizer = ObservationNormalizer(obs_space.shape, config.learner.ppo.obs_clip, config.learner.ppo.normalize_obs)
    normalizer.stats.load_state_dict({k: state[key(OBS_NORM, k)] for k in STATISTICS})
    return policy, normalizer
