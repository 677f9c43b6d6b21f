"""How hard the bandit methods' joint term pushes, next to PPO's: the gradient ratio (issue 25).

On one minibatch, for each of M Gaussian actors: the norm over the actor's parameters of the
gradient of ``lambda * det(beta K + (1 - beta) I)`` (the joint term, through the hub's output
gradients, :func:`pdo.algorithms.joint_diversity.joint_output_gradients`) over that of ``(1 - lambda)`` times
the PPO actor loss. The PPO loss is the clipped objective at ratio 1 with advantages drawn from
N(0, 1) (normalised per minibatch, as the learner does) and actions from the policy: at the
start of an update its minibatch gradient is mostly noise, which is what the floor is about.

The floor (:func:`ratio_floor`): over ``T`` minibatch steps a term whose direction holds moves
the weights ~ ``r T`` Adam steps, the noise of PPO's minibatch gradient ~ ``sqrt(T)``, so the term
shows over a bandit round (the unit at which lambda is judged) only if ``r > 1 / sqrt(T)``.

Pure torch: no processes, no transport.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pdo.agent.nets import GaussianPolicy
from pdo.algorithms.joint_diversity import joint_output_gradients


def ratio_floor(batch_size: int, minibatch_size: int, update_epochs: int, eval_interval: int) -> float:
    """``1 / sqrt(T)``, ``T`` the minibatch steps between two evaluations (one bandit round)."""
    steps = math.ceil(batch_size / minibatch_size) * update_epochs * eval_interval
    return 1.0 / math.sqrt(steps)


def _norm(grads) -> float:
    return math.sqrt(sum(float(g.square().sum()) for g in grads if g is not None))


@dataclass(frozen=True)
class TermStrength:
    reward: list[float]  # |(1 - lambda) grad L_PPO| per actor
    diversity: list[float]  # |lambda grad det| per actor
    det: float
    mean_offset: float  # RMS over (policy, state, dim) of the means' offsets from the population mean

    @property
    def ratios(self) -> list[float]:
        return [d / r for d, r in zip(self.diversity, self.reward, strict=True)]


def trained_like(policies: list[GaussianPolicy], gain: float, seed: int) -> None:
    """Re-draw each actor's mean head with ``gain`` (the init uses 0.01): separated policies, as after training."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for policy in policies:
            weight = torch.empty_like(policy.mean_head.weight)
            policy.mean_head.weight.copy_(torch.nn.init.orthogonal_(weight, gain, generator=generator))


def term_strength(policies: list[GaussianPolicy], obs: torch.Tensor, weight: float, beta: float, *,
                  normalization: str, include_std: bool, ent_coef: float = 0.0, seed: int = 0) -> TermStrength:
    """The two terms' actor-gradient norms on the minibatch ``obs`` (shared by every actor here)."""
    generator = torch.Generator().manual_seed(seed)
    outputs, reward = [], []
    for policy in policies:
        params = list(policy.parameters())
        with torch.no_grad():
            mean, std = policy(obs)
            actions = mean + std * torch.randn(mean.shape, generator=generator)
        advantages = torch.randn(len(obs), generator=generator)
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        log_prob, entropy = policy.evaluate_actions(obs, actions)
        ratio = torch.exp(log_prob - log_prob.detach())  # 1, with the gradient of log pi
        loss = -(advantages * ratio).mean() - ent_coef * entropy.mean()
        reward.append(_norm(torch.autograd.grad((1.0 - weight) * loss, params, allow_unused=True)))
        mean, std = policy(obs)
        outputs.append({"means": mean, "stds": std})
    joint = joint_output_gradients("w2", [{k: v.detach() for k, v in o.items()} for o in outputs], beta, weight,
                                   include_std=include_std, normalization=normalization)
    diversity = []
    for policy, output, grads in zip(policies, outputs, joint.grads, strict=True):
        names = sorted(grads)
        parameter_grads = torch.autograd.grad([output[n] for n in names], list(policy.parameters()),
                                              [grads[n].to(output[n].dtype) for n in names], allow_unused=True)
        diversity.append(_norm(parameter_grads))
    with torch.no_grad():
        means = torch.stack([o["means"] for o in outputs])
        offset = float((means - means.mean(0)).square().mean().sqrt())
    return TermStrength(reward=reward, diversity=diversity, det=joint.det, mean_offset=offset)
