"""PPO and PPG losses as pure functions of tensors (Schulman et al. 2017; Cobbe et al. 2021)."""

from __future__ import annotations

from typing import NamedTuple

import torch


class PolicyLoss(NamedTuple):
    loss: torch.Tensor
    approx_kl: torch.Tensor  # the low-variance estimator (ratio - 1) - log ratio
    clip_fraction: torch.Tensor


def normalize_advantages(advantages: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    return (advantages - advantages.mean()) / (advantages.std(unbiased=False) + eps)


def clipped_policy_loss(
    new_logprobs: torch.Tensor,
    old_logprobs: torch.Tensor,
    advantages: torch.Tensor,
    clip_coef: float,
    diagnose: bool = True,
) -> PolicyLoss:
    """``-E[min(r A, clip(r, 1-eps, 1+eps) A)]`` with ``r = exp(new - old)``.

    ``diagnose=False`` skips the KL and clip-fraction diagnostics (NaN), which cost a sixth of
    a small network's minibatch step on CPU.
    """
    log_ratio = new_logprobs - old_logprobs
    ratio = log_ratio.exp()
    unclipped = ratio * advantages
    clipped = ratio.clamp(1.0 - clip_coef, 1.0 + clip_coef) * advantages
    if not diagnose:
        nan = torch.full((), float("nan"))
        return PolicyLoss(-torch.min(unclipped, clipped).mean(), nan, nan)
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
        clip_fraction = ((ratio - 1.0).abs() > clip_coef).float().mean()
    return PolicyLoss(-torch.min(unclipped, clipped).mean(), approx_kl, clip_fraction)


def value_loss(
    new_values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    clip_coef: float | None,
) -> torch.Tensor:
    """``0.5 E[(V - R)^2]``; with ``clip_coef`` the PPO reference code's clipped variant
    ``0.5 E[max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2)]``."""
    squared = (new_values - returns).square()
    if clip_coef is None:
        return 0.5 * squared.mean()
    clipped = old_values + (new_values - old_values).clamp(-clip_coef, clip_coef)
    return 0.5 * torch.max(squared, (clipped - returns).square()).mean()


def ppg_aux_loss(
    aux_values: torch.Tensor,
    returns: torch.Tensor,
    kl_to_old_policy: torch.Tensor,
    beta_clone: float,
) -> torch.Tensor:
    """PPG's joint auxiliary loss: distil the value into the policy's auxiliary head while a
    behaviour-cloning KL keeps the policy where it was, ``0.5 E[(V_aux - R)^2] + beta KL``."""
    return 0.5 * (aux_values - returns).square().mean() + beta_clone * kl_to_old_policy.mean()
