"""Build the learner a config names."""

from __future__ import annotations

from pdo.config import RunConfig

from .ppg import PPGLearner
from .ppo import PPOLearner


def make_learner(config: RunConfig, seed: int) -> PPOLearner:
    """PPO or PPG per ``config.learner.algo``; ``seed`` is the process's derived seed."""
    return PPGLearner(config, seed) if config.learner.algo == "ppg" else PPOLearner(config, seed)
