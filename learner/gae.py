"""Generalised advantage estimation (Schulman et al. 2016), pure torch.

Time-major tensors of shape ``(T, N)``: ``rewards[t]`` follows the action at ``t``;
``dones[t]`` is 1 when the episode *ended* at step ``t``, by termination *or* truncation, so
the lambda-trace never crosses an episode boundary. A truncation is bootstrapped exactly once,
by the rollout, which adds ``gamma * V(final obs)`` to the last reward of a time-limit ending
(``values[t + 1]`` there belongs to the next episode's first observation and must not count).
"""

from __future__ import annotations

import torch


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns (``advantages + values``), both ``(T, N)``.

    ``next_value``: ``V(s_T)`` of the observation after the last step, shape ``(N,)``.
    """
    if rewards.shape != values.shape or rewards.shape != dones.shape:
        raise ValueError(f"rewards {tuple(rewards.shape)}, values {tuple(values.shape)} and dones "
                         f"{tuple(dones.shape)} must share one (T, N) shape")
    steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(steps)):
        following = next_value if t == steps - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * following * alive - values[t]
        last = delta + gamma * gae_lambda * alive * last
        advantages[t] = last
    return advantages, advantages + values
