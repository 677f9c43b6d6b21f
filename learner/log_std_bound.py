"""The log std's upper bound at a point of training (pure): constant, or annealed linearly (issue 24)."""

from __future__ import annotations

from pdo.config import PPOConfig


def log_std_bound(ppo: PPOConfig, env_steps: int, budget: int) -> float | None:
    """``max_log_std`` moved linearly towards ``max_log_std_final`` over ``max_log_std_anneal_steps``
    (default: the budget), then held; None when unbounded. Only a bound: the projection after each
    optimiser step applies it, so the log std stays free below it."""
    if ppo.max_log_std is None or ppo.max_log_std_final is None:
        return ppo.max_log_std
    span = ppo.max_log_std_anneal_steps or budget
    frac = min(1.0, max(0, env_steps) / span)
    return ppo.max_log_std + frac * (ppo.max_log_std_final - ppo.max_log_std)
