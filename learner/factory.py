"""Build the learner a config names."""

from __future__ import annotations

from pdo.config import RunConfig

from .ddes_learner import DDESLearner
from .ppg import PPGLearner
from .ppo import PPOLearner

LEARNERS: dict[str, type[PPOLearner]] = {"ppo": PPOLearner, "ppg": PPGLearner, "ddes": DDESLearner}


def make_learner(config: RunConfig, seed: int) -> PPOLearner:
    """PPO, PPG or DDES per ``config.learner.algo``; ``seed`` is the process's derived seed."""
    return LEARNERS[config.learner.algo](config, seed)
