"""DDES (Hong et al. 2018) on PPO or PPG: each policy minibatch loss gains ``-mean_i(alpha_i D(pi, pi'_i))``.

The rules and their sources are in ``docs/methods/ddes.md``; the pure parts (buffer, distances,
alpha schedules, loss term) in :mod:`.ddes`. One mixin, :class:`DDESTerm`, over either base
(``learner.ddes.base``): both route their clipped-objective minibatches through ``_ppo_loss``, PPG
in its policy phase only, so its value epochs and auxiliary phase stay PPG's own.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pdo.config import RunConfig

from .ddes import DistanceBasedAlpha, PerformanceBasedAlpha, PriorPolicyBuffer, ddes_loss
from .ppg import PPGLearner
from .ppo import PPOLearner, Rollout

DDES_DIAGNOSTICS = ("ddes_alpha", "ddes_distance", "ddes_priors")


class DDESTerm:
    """The DDES term over a ring buffer of this learner's recent policies, mixed into a PPO-family
    learner (first in the bases, so that its ``_ppo_loss`` and ``update`` wrap the learner's).

    One iteration: the base's update (PPO's epochs, or PPG's policy phase), each clipped-objective
    minibatch loss plus :func:`ddes_loss` once the buffer holds a prior; then distance mode adapts
    ``alpha`` to the update's mean distance; then the updated policy goes into the buffer (every
    ``refresh_interval`` iterations) with ``performance``, the mean return of the episodes that
    ended in the rollout (the last known one when none ended).
    Performance modes rank the priors' performances when the next update starts; until an
    episode has ended there is nothing to rank, so they store no prior before that.

    Checkpoints (:func:`~pdo.learner.state.learner_state`) hold the base's state only, by choice:
    neither the buffer nor ``alpha`` is saved (``learner/state.py`` has no place for entries of
    one learner kind). A resumed learner starts with an empty buffer, which refills over the next
    ``buffer_size * refresh_interval`` iterations, and with ``alpha = initial_alpha``.
    :meth:`state_replaced` (exploitation or resume) clears the buffer and the last known return,
    which belonged to the replaced policy; ``alpha`` stays, like the learner's own counters.
    """

    def __init__(self, config: RunConfig, seed: int) -> None:
        super().__init__(config, seed)
        ddes = config.learner.ddes
        self.buffer = PriorPolicyBuffer(ddes.buffer_size, ddes.refresh_interval)
        self.scaling: DistanceBasedAlpha | PerformanceBasedAlpha = (
            DistanceBasedAlpha(ddes.initial_alpha, ddes.delta, ddes.grow, ddes.shrink, ddes.max_alpha)
            if ddes.alpha_mode == "distance" else PerformanceBasedAlpha(ddes.alpha_mode))
        self.performance: float | None = None
        self._alpha: float | np.ndarray | None = None  # set during an update that has priors
        self._distances: list[torch.Tensor] = []

    def state_replaced(self) -> None:
        """The priors and their returns belong to the replaced policy."""
        super().state_replaced()
        self.buffer.clear()
        self.performance = None

    def _ppo_loss(
        self, batch: dict[str, torch.Tensor], with_value: bool = True, diagnose: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        # extending the minibatch loss, not copying PPO's epoch loop, keeps every later change to it
        loss, diagnostics = super()._ppo_loss(batch, with_value, diagnose)
        if self._alpha is None:
            return loss, diagnostics
        term, distances = ddes_loss(self.policy, batch["obs"], self.buffer, self._alpha,
                                    kind=self.config.learner.ddes.distance)
        self._distances.append(distances.mean())
        return loss + term, diagnostics

    def _prior_alpha(self) -> float | np.ndarray:
        if isinstance(self.scaling, DistanceBasedAlpha):
            return self.scaling.alpha
        return self.scaling.update(self.buffer.performances())

    def update(self, rollout: Rollout) -> dict[str, float]:
        self._alpha = self._prior_alpha() if self.buffer else None
        self._distances = []
        try:
            stats = super().update(rollout)
        finally:
            alpha, self._alpha = self._alpha, None
        distance = float(torch.stack(self._distances).mean()) if self._distances else math.nan
        if isinstance(self.scaling, DistanceBasedAlpha):
            if self._distances:
                self.scaling.update(distance)
            alpha = self.scaling.alpha if alpha is None else alpha
        if rollout.episode_returns:
            self.performance = float(np.mean(rollout.episode_returns))
        if isinstance(self.scaling, DistanceBasedAlpha) or self.performance is not None:
            self.buffer.maybe_add(self.policy, self.iteration, self.performance)
        # the alpha this update used (the mean of the per-prior ones); nan where it had none
        stats.update(ddes_alpha=math.nan if alpha is None else float(np.mean(alpha)), ddes_distance=distance,
                     ddes_priors=float(len(self.buffer)))
        return stats


class DDESLearner(DDESTerm, PPOLearner):
    """PPO plus the DDES term (``learner.ddes.base: ppo``)."""


class DDESPPGLearner(DDESTerm, PPGLearner):
    """PPG plus the DDES term in its policy phase (``learner.ddes.base: ppg``, the MuJoCo configs)."""
