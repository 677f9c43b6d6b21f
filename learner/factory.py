"""Build the learner a config names."""

from __future__ import annotations

from pdo.config import RunConfig

from .ddes_learner import DDESLearner, DDESPPGLearner
from .ppg import PPGLearner
from .ppo import PPOLearner

LEARNERS: dict[str, type[PPOLearner]] = {"ppo": PPOLearner, "ppg": PPGLearner}
DDES_LEARNERS: dict[str, type[PPOLearner]] = {"ppo": DDESLearner, "ppg": DDESPPGLearner}  # by learner.ddes.base


def make_learner(config: RunConfig, seed: int) -> PPOLearner:
    """PPO, PPG or DDES (on ``learner.ddes.base``) per ``config.learner.algo``; ``seed`` is the process's
    derived seed."""
    learner = config.learner
    kind = DDES_LEARNERS[learner.ddes.base] if learner.algo == "ddes" else LEARNERS[learner.algo]
    return kind(config, seed)
