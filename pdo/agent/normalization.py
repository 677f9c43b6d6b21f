"""Running statistics for observation normalisation and reward scaling (pure numpy).

The learner state carries these statistics, so exploitation copies them with the weights
(paper: "replace the worst performing agent with model weights, optimizer, rewards and state
normalization information").
"""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """Mean and variance of a stream of batches, merged with Chan et al.'s parallel formula."""

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = float(epsilon)  # a tiny prior count avoids a zero-variance start

    def update(self, batch: np.ndarray) -> None:
        """``batch``: ``(n, *shape)``."""
        batch = np.asarray(batch, np.float64)
        if batch.shape[1:] != self.mean.shape:
            raise ValueError(f"batch shape {batch.shape[1:]} does not match the statistics {self.mean.shape}")
        if len(batch) == 0:
            return
        batch_mean, batch_var, n = batch.mean(0), batch.var(0), len(batch)
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var = m2 / total
        self.count = total

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": np.array(self.count)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        mean, var = np.asarray(state["mean"], np.float64), np.asarray(state["var"], np.float64)
        if mean.shape != self.mean.shape or var.shape != self.var.shape:
            raise ValueError(f"statistics of shape {mean.shape} cannot load into {self.mean.shape}")
        if (var < 0).any() or float(state["count"]) <= 0:
            raise ValueError("variance must be >= 0 and count > 0")
        self.mean, self.var, self.count = mean.copy(), var.copy(), float(state["count"])


class ObservationNormalizer:
    """``(obs - mean) / sqrt(var + eps)``, clipped; statistics update only while training."""

    def __init__(self, shape: tuple[int, ...], clip: float = 10.0, enabled: bool = True, eps: float = 1e-8):
        self.stats = RunningMeanStd(shape)
        self.clip, self.enabled, self.eps = clip, enabled, eps

    def __call__(self, obs: np.ndarray, update: bool = False) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        if not self.enabled:
            return obs.astype(np.float32)
        if update:
            self.stats.update(obs.reshape(-1, *self.stats.mean.shape))
        normalized = (obs - self.stats.mean) / np.sqrt(self.stats.var + self.eps)
        return np.clip(normalized, -self.clip, self.clip).astype(np.float32)


class RewardScaler:
    """Divides rewards by the running std of the discounted return (as SB3's VecNormalize and
    the PPO reference code do); the mean is not subtracted, so the sign of rewards is kept."""

    def __init__(
        self, num_envs: int, gamma: float, clip: float = 10.0, enabled: bool = True, eps: float = 1e-8
    ) -> None:
        self.stats = RunningMeanStd(())
        self.returns = np.zeros(num_envs, np.float64)
        self.gamma, self.clip, self.enabled, self.eps = gamma, clip, enabled, eps

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Scale one vector step of rewards; ``dones`` (terminated or truncated) resets the return."""
        rewards = np.asarray(rewards, np.float64)
        if not self.enabled:
            return rewards.astype(np.float32)
        self.returns = self.returns * self.gamma + rewards
        self.stats.update(self.returns)
        self.returns[np.asarray(dones, bool)] = 0.0
        scaled = rewards / np.sqrt(self.stats.var + self.eps)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)
