"""DDES: diversity-driven exploration (Hong et al., NeurIPS 2018), the pure parts a PPO learner calls.

The paper's loss (its Section 3, Eq. 1) is ``L_D = L - E_{pi' in Pi'}[alpha * D(pi, pi')]``: the
learner's loss ``L`` minus a scaled distance between the current policy ``pi`` and each prior
policy ``pi'`` of a small set ``Pi'`` of recent policies. Minimising ``L_D`` pushes ``pi`` away
from the prior policies where ``alpha > 0`` and towards them where ``alpha < 0``.

What is here (no processes, no transport, no file I/O):

* :class:`PriorPolicyBuffer`: a ring buffer of frozen copies of recent policies (oldest evicted
  first), each with the performance it had when it was stored;
* :func:`gaussian_kl`, :func:`categorical_kl` and :func:`policy_distance`: the distance
  ``D(pi, pi')`` on a batch of states, differentiable w.r.t. the current policy only;
* :class:`DistanceBasedAlpha` (one ``alpha``, grown or shrunk against a threshold ``delta``) and
  :class:`PerformanceBasedAlpha` (one ``alpha_i`` per prior policy from the priors' returns,
  "proactive" in [-1, 1] or "reactive" in [0, 1]);
* :func:`ddes_loss`: the term to **add** to the (minimised) PPO loss.

Typical use in a PPO update (the observations are the ones the current policy sees, i.e. already
normalised; the prior policies are evaluated on the same tensors)::

    buffer = PriorPolicyBuffer()                       # 5 priors, refreshed every iteration
    scaling = DistanceBasedAlpha(initial=0.1, delta=0.05)
    ...
    for batch in minibatches:
        loss = ppo_loss(batch)
        if buffer:
            term, distances = ddes_loss(policy, batch["obs"], buffer, scaling.alpha)
            loss = loss + term
        step(loss)
    if buffer:
        scaling.update(float(distances.mean()))
    buffer.maybe_add(policy, iteration, performance=mean_episode_return)

``docs/methods/ddes.md`` gives the paper's rules, where each comes from and which of them could
not be checked against the paper's text.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn

DistanceKind = Literal["kl", "reverse_kl", "mse"]
DISTANCE_KINDS: tuple[str, ...] = ("kl", "reverse_kl", "mse")
# A closed-form KL can come out a rounding error below zero; anything lower is a caller's bug.
_NEGATIVE_TOLERANCE = 1e-6


# --------------------------------------------------------------------------- prior policies


@dataclass(frozen=True)
class PriorPolicy:
    """One stored prior policy: a frozen deep copy, the iteration it was taken at, its performance.

    ``performance`` is what the performance-based scaling compares (the mean episodic return the
    policy obtained while it was the current one); ``None`` when the caller did not give one.
    """

    policy: nn.Module
    iteration: int
    performance: float | None


class PriorPolicyBuffer:
    """Ring buffer of the ``capacity`` most recent prior policies; the oldest is evicted first.

    ``refresh_interval``: :meth:`maybe_add` stores the policy only at iterations that are a
    multiple of it (1: every iteration, so the buffer always holds the policies of the last
    ``capacity`` iterations). The stored copies are in eval mode with ``requires_grad`` off: no
    gradient ever reaches them, and later changes to the live policy do not change them.
    """

    def __init__(self, capacity: int = 5, refresh_interval: int = 1) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be a positive int, got {capacity!r}")
        if isinstance(refresh_interval, bool) or not isinstance(refresh_interval, int) or refresh_interval < 1:
            raise ValueError(f"refresh_interval must be a positive int, got {refresh_interval!r}")
        self.capacity = capacity
        self.refresh_interval = refresh_interval
        self._priors: deque[PriorPolicy] = deque(maxlen=capacity)

    def __len__(self) -> int:
        return len(self._priors)

    def __iter__(self) -> Iterator[PriorPolicy]:
        """Oldest first."""
        return iter(self._priors)

    def __getitem__(self, index: int) -> PriorPolicy:
        return self._priors[index]

    @property
    def discrete(self) -> bool | None:
        """Whether the stored policies are categorical (None while empty)."""
        return None if not self._priors else bool(self._priors[0].policy.discrete)

    def performances(self) -> list[float]:
        """The stored performances, oldest first; refused if any prior was stored without one."""
        missing = [p.iteration for p in self._priors if p.performance is None]
        if missing:
            raise ValueError(f"the priors of iterations {missing} were stored without a performance")
        return [float(p.performance) for p in self._priors]  # type: ignore[arg-type]

    def add(self, policy: nn.Module, iteration: int, performance: float | None = None) -> PriorPolicy:
        """Store a frozen copy of ``policy`` (evicting the oldest when full) and return it."""
        if not hasattr(policy, "discrete"):
            raise TypeError(f"expected a pdo.agent.nets policy (with a 'discrete' attribute), "
                            f"got {type(policy).__name__}")
        if self._priors and bool(policy.discrete) != self.discrete:
            raise ValueError("cannot mix Gaussian and categorical policies in one buffer")
        if isinstance(iteration, bool) or not isinstance(iteration, int | np.integer):
            raise TypeError(f"iteration must be an int, got {iteration!r}")
        if self._priors and iteration <= self._priors[-1].iteration:
            raise ValueError(f"iteration {iteration} is not after the newest stored one ({self._priors[-1].iteration})")
        if performance is not None:
            performance = float(performance)
            if not math.isfinite(performance):
                raise ValueError(f"performance must be finite, got {performance}")
        frozen = copy.deepcopy(policy).eval().requires_grad_(False)
        prior = PriorPolicy(frozen, int(iteration), performance)
        self._priors.append(prior)
        return prior

    def maybe_add(self, policy: nn.Module, iteration: int, performance: float | None = None) -> bool:
        """:meth:`add` when ``iteration`` is a multiple of ``refresh_interval``; whether it stored."""
        if iteration % self.refresh_interval != 0:
            return False
        self.add(policy, iteration, performance)
        return True

    def clear(self) -> None:
        """Forget every prior (e.g. after the learner loaded another agent's weights)."""
        self._priors.clear()


# --------------------------------------------------------------------------- distances


def gaussian_kl(mean_p: torch.Tensor, std_p: torch.Tensor, mean_q: torch.Tensor, std_q: torch.Tensor) -> torch.Tensor:
    """``KL(N(mean_p, std_p^2) || N(mean_q, std_q^2))`` of diagonal Gaussians, summed over the last dim.

    Per dimension: ``log(std_q / std_p) + (std_p^2 + (mean_p - mean_q)^2) / (2 std_q^2) - 1/2``.
    Shapes ``(..., A)`` (broadcast) -> ``(...)``.
    """
    tensors = {"mean_p": mean_p, "std_p": std_p, "mean_q": mean_q, "std_q": std_q}
    for name, value in tensors.items():
        if not isinstance(value, torch.Tensor):
            raise TypeError(f"{name} must be a tensor, got {type(value).__name__}")
        if value.dim() == 0:
            raise ValueError(f"{name} needs an action dimension (shape (..., A)), got a scalar")
    if bool((std_p <= 0).any()) or bool((std_q <= 0).any()):
        raise ValueError("standard deviations must be positive")
    var_q = std_q.square()
    per_dim = torch.log(std_q / std_p) + (std_p.square() + (mean_p - mean_q).square()) / (2.0 * var_q) - 0.5
    return per_dim.sum(-1)


def categorical_kl(log_p: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    """``KL(p || q) = sum_a p(a) (log p(a) - log q(a))`` from normalised log-probabilities ``(..., A)``.

    Actions with ``p(a) = 0`` contribute 0 (``0 log 0 = 0``).
    """
    if log_p.shape[-1] != log_q.shape[-1]:
        raise ValueError(f"action counts differ: {log_p.shape[-1]} and {log_q.shape[-1]}")
    p = log_p.exp()
    terms = torch.where(p > 0, p * (log_p - log_q), torch.zeros_like(p))
    return terms.sum(-1)


def _outputs(policy: nn.Module, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, std) of a Gaussian policy, or (log-probs, probs) of a categorical one."""
    if policy.discrete:
        log_probs = policy.distribution(obs).logits  # Categorical normalises its logits to log-probs
        return log_probs, log_probs.exp()
    mean, std = policy(obs)
    return mean, std


def _distance(current: tuple[torch.Tensor, torch.Tensor], prior: tuple[torch.Tensor, torch.Tensor],
              discrete: bool, kind: str) -> torch.Tensor:
    if kind == "mse":  # squared distance of the means (Gaussian) or of the probability vectors
        a, b = (current[1], prior[1]) if discrete else (current[0], prior[0])
        return (a - b).square().sum(-1)
    p, q = (current, prior) if kind == "kl" else (prior, current)
    if discrete:
        return categorical_kl(p[0], q[0])
    return gaussian_kl(p[0], p[1], q[0], q[1])


def _check_obs(obs: torch.Tensor) -> None:
    if not isinstance(obs, torch.Tensor):
        raise TypeError(f"obs must be a tensor, got {type(obs).__name__}")
    if not obs.is_floating_point():
        raise TypeError(f"obs must be a floating-point tensor, got {obs.dtype}")
    if obs.dim() < 2 or obs.shape[0] == 0:
        raise ValueError(f"obs must be a non-empty batch of states (S, obs_dim), got shape {tuple(obs.shape)}")
    if not bool(torch.isfinite(obs).all()):
        raise ValueError("obs contains NaN or inf")


def policy_distance(
    policy: nn.Module, obs: torch.Tensor, priors: PriorPolicyBuffer | Sequence[nn.Module], kind: DistanceKind = "kl"
) -> torch.Tensor:
    """``D(pi, pi'_i)`` for every prior ``i``: the per-state distance averaged over the states.

    ``kind``: ``"kl"`` = ``KL(pi || pi')`` (default), ``"reverse_kl"`` = ``KL(pi' || pi)``,
    ``"mse"`` = squared Euclidean distance of the Gaussian means (of the action probabilities
    for categorical policies), the analogue of the paper's MSE for deterministic actors. Returns a
    ``(len(priors),)`` tensor that carries the gradient w.r.t. ``policy``'s parameters only (the
    priors are evaluated without a graph).
    """
    if kind not in DISTANCE_KINDS:
        raise ValueError(f"unknown distance kind {kind!r}; expected one of {DISTANCE_KINDS}")
    _check_obs(obs)
    modules = [p.policy for p in priors] if isinstance(priors, PriorPolicyBuffer) else list(priors)
    if not modules:
        raise ValueError("no prior policies: skip the DDES term until the buffer holds one")
    discrete = bool(policy.discrete)
    if any(bool(m.discrete) != discrete for m in modules):
        raise ValueError("the current policy and the prior policies must be of the same kind")
    current = _outputs(policy, obs)
    distances = []
    for module in modules:
        with torch.no_grad():
            prior = _outputs(module, obs)
        if prior[0].shape != current[0].shape:
            raise ValueError(f"prior policy outputs {tuple(prior[0].shape)}, current {tuple(current[0].shape)}")
        distances.append(_distance(current, prior, discrete, kind).mean())
    return torch.stack(distances)


# --------------------------------------------------------------------------- alpha scaling


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


class DistanceBasedAlpha:
    """One ``alpha`` for every prior, adapted to keep the measured distance near ``delta``.

    :meth:`update` with the measured ``E_{pi'}[D(pi, pi')]``: ``alpha <- grow * alpha`` when the
    distance is at most ``delta`` (the policy is too close to its priors: push harder), else
    ``alpha <- shrink * alpha``. Defaults ``grow = 1.01``, ``shrink = 0.99``. ``max_alpha``
    (None: unbounded, as the rule is stated) caps the growth.
    """

    def __init__(
        self, initial: float, delta: float, grow: float = 1.01, shrink: float = 0.99, max_alpha: float | None = None
    ) -> None:
        self.alpha = _finite("initial", initial)
        self.delta = _finite("delta", delta)
        self.grow = _finite("grow", grow)
        self.shrink = _finite("shrink", shrink)
        if self.alpha <= 0:
            raise ValueError(f"initial alpha must be positive, got {self.alpha}")
        if self.delta < 0:
            raise ValueError(f"delta must be non-negative, got {self.delta}")
        if not (self.grow > 1.0 and 0.0 < self.shrink < 1.0):
            raise ValueError(f"need grow > 1 and 0 < shrink < 1, got grow={self.grow}, shrink={self.shrink}")
        self.max_alpha = None if max_alpha is None else _finite("max_alpha", max_alpha)
        if self.max_alpha is not None and self.max_alpha < self.alpha:
            raise ValueError(f"max_alpha {self.max_alpha} is below the initial alpha {self.alpha}")

    def update(self, distance: float) -> float:
        """Adapt ``alpha`` to the measured mean distance and return the new value."""
        distance = _finite("distance", distance)
        if distance < -_NEGATIVE_TOLERANCE:
            raise ValueError(f"a distance cannot be negative, got {distance}")
        self.alpha *= self.grow if distance <= self.delta else self.shrink
        if self.max_alpha is not None:
            self.alpha = min(self.alpha, self.max_alpha)
        return self.alpha


class PerformanceBasedAlpha:
    """One ``alpha_i`` per prior policy from the priors' performances ``P_i``.

    With ``r_i = (P_i - P_min) / (P_max - P_min)`` (min and max over the priors, and over
    ``current`` too when :meth:`update` is given it):

    * ``"proactive"``: ``alpha_i = -(2 r_i - 1)`` in [-1, 1]: repelled (+1) from the worst prior,
      attracted (-1) to the best;
    * ``"reactive"``: ``alpha_i = 1 - r_i`` in [0, 1]: repelled from the worst prior, indifferent
      to the best.

    When every performance is equal (``P_max = P_min``), ``r_i = 1/2`` for all (our choice: no
    ranking, the middle of the range): 0 (proactive) or 1/2 (reactive).
    """

    MODES = ("proactive", "reactive")

    def __init__(self, mode: Literal["proactive", "reactive"] = "proactive") -> None:
        if mode not in self.MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {self.MODES}")
        self.mode = mode
        self.alpha = np.zeros(0)

    def update(self, performances: Sequence[float], current: float | None = None) -> np.ndarray:
        """Recompute ``alpha_i`` for the priors' performances (buffer order) and return them."""
        perf = np.asarray(performances, dtype=np.float64)
        if perf.ndim != 1 or perf.size == 0:
            raise ValueError(f"performances must be a non-empty 1-D sequence, got shape {perf.shape}")
        if not np.isfinite(perf).all():
            raise ValueError("performances must be finite")
        pool = perf if current is None else np.append(perf, _finite("current", current))
        low, high = pool.min(), pool.max()
        rank = np.full_like(perf, 0.5) if high == low else (perf - low) / (high - low)
        self.alpha = 1.0 - 2.0 * rank if self.mode == "proactive" else 1.0 - rank
        return self.alpha.copy()


# --------------------------------------------------------------------------- the loss term


def ddes_loss(
    policy: nn.Module,
    obs: torch.Tensor,
    priors: PriorPolicyBuffer | Sequence[nn.Module],
    alpha: float | Sequence[float] | np.ndarray | torch.Tensor,
    kind: DistanceKind = "kl",
) -> tuple[torch.Tensor, torch.Tensor]:
    """The DDES term to ADD to the minimised PPO loss, and the per-prior distances (detached).

    ``term = -mean_i(alpha_i * D(pi, pi'_i))``: the paper's ``-E_{pi' in Pi'}[alpha D(pi, pi')]``
    with the expectation taken uniformly over the stored priors. ``alpha``: a scalar (distance-
    based scaling) or one value per prior in buffer order (performance-based). With ``alpha > 0``
    minimising ``loss + term`` increases the distance to the priors; with ``alpha < 0`` it
    decreases it. The term's gradient flows into ``policy`` only.
    """
    distances = policy_distance(policy, obs, priors, kind)
    weights = torch.as_tensor(np.asarray(alpha, dtype=np.float64) if not isinstance(alpha, torch.Tensor) else alpha)
    weights = weights.to(device=distances.device, dtype=distances.dtype)
    if weights.dim() > 1 or (weights.dim() == 1 and weights.shape[0] != distances.shape[0]):
        raise ValueError(f"alpha must be a scalar or hold one value per prior ({distances.shape[0]}), "
                         f"got shape {tuple(weights.shape)}")
    if not bool(torch.isfinite(weights).all()):
        raise ValueError("alpha must be finite")
    term = -(weights * distances).mean()
    return term, distances.detach()
