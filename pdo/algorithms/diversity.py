"""Diversity math of the paper: policy-similarity kernels and the surrogate determinant.

Shapes: ``M`` policies, ``S`` sampled states, ``A`` action dimensions (or discrete actions).

* Discrete actions: ``K_ij = mean_s [1 - JSD(pi_i(.|s), pi_j(.|s)) / ln 2]`` (paper, "Learning to
  Score Population Diversity").
* Diagonal Gaussians: the closed-form 2-Wasserstein distance, put through an RBF kernel whose
  length-scale comes from variance normalisation, pooled over states or per state (see
  :func:`kernel_matrix_gaussian`).
* Diversity objective: ``det(beta K + (1 - beta) I)`` (the paper's ``J_D``, also what the
  public code maximises) or its log, through a Cholesky factor (paper, "Surrogate Determinant
  Regularization"); positive definite even when two agents are copies.

Pure torch: no processes, no transport.
"""

from __future__ import annotations

import math

import torch

LN2 = math.log(2.0)
#: floor ("pooled") or additive term ("per_state", as the public code) of the variance
#: normaliser: a population whose actions do not vary at all gets no division by zero.
VARIANCE_FLOOR = 1e-8


def _kl_terms(p: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """sum_x p log(p / m) with 0 log 0 = 0 and no NaN gradient where p = 0."""
    positive = p > 0
    ratio = torch.where(positive, p / torch.where(positive, m, torch.ones_like(m)), torch.ones_like(p))
    return torch.where(positive, p * torch.log(ratio), torch.zeros_like(p)).sum(-1)


def jsd(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Jensen-Shannon divergence (natural log) between categorical distributions.

    ``p``, ``q``: probabilities along the last dim, broadcastable leading dims. Returns the
    broadcast leading shape; values lie in ``[0, ln 2]``.
    """
    m = 0.5 * (p + q)
    return 0.5 * _kl_terms(p, m) + 0.5 * _kl_terms(q, m)


def w2_squared(
    mean_a: torch.Tensor,
    std_a: torch.Tensor,
    mean_b: torch.Tensor,
    std_b: torch.Tensor,
    include_std: bool = True,
) -> torch.Tensor:
    """Squared 2-Wasserstein distance between diagonal Gaussians along the last dim.

    ``||m_a - m_b||^2 + ||s_a - s_b||^2`` (paper eq. "wd2_u"); the std term is dropped when
    ``include_std`` is False (the paper's dogfight setting, which evaluates deterministically).
    """
    squared = (mean_a - mean_b).square().sum(-1)
    if include_std:
        squared = squared + (std_a - std_b).square().sum(-1)
    return squared


def _check_population(name: str, tensor: torch.Tensor) -> None:
    if tensor.dim() != 3:
        raise ValueError(f"{name} must have shape (M, S, A), got {tuple(tensor.shape)}")
    if tensor.shape[0] < 1 or tensor.shape[1] < 1 or tensor.shape[2] < 1:
        raise ValueError(f"{name} must have M, S, A >= 1, got {tuple(tensor.shape)}")


def kernel_matrix_categorical(probs: torch.Tensor) -> torch.Tensor:
    """``(M, S, A)`` action probabilities -> ``(M, M)`` kernel ``mean_s 1 - JSD / ln 2``."""
    _check_population("probs", probs)
    divergence = jsd(probs.unsqueeze(1), probs.unsqueeze(0))  # (M, M, S)
    kernel = (1.0 - divergence / LN2).mean(-1)
    return _symmetrise_unit_diagonal(kernel)


#: the variance normalisers of :func:`kernel_matrix_gaussian`
NORMALIZATIONS = ("pooled", "per_state")


def kernel_matrix_gaussian(
    means: torch.Tensor, stds: torch.Tensor, include_std: bool = True, normalization: str = "pooled"
) -> torch.Tensor:
    """``(M, S, A)`` means and stds -> ``(M, M)`` RBF kernel of the 2-Wasserstein distance.

    Per state ``s``: ``K_ij(s) = exp(-(1 / 2A) sum_a [dmean_a^2 + include_std * dstd_a^2] / v_a)``,
    then ``K = mean_s K(s)``. The variance normaliser ``v`` replaces the RBF length-scale (the
    paper's "variance normalization to eliminate sigma^2"); it is detached so that the diversity
    gradient moves the policies, not the yardstick.

    * ``"pooled"``: ``v_a`` is the variance of action dimension ``a`` under the mixture of all
      policies over all sampled states, ``Var_{i,s}(mean) + E_{i,s}[std^2]`` (law of total
      variance), floored at 1e-8. The std term stays in the yardstick even when ``include_std``
      drops it from the distance: normalising by the spread of the means alone would call a
      nearly identical population (tiny spread) maximally diverse after a tiny change.
    * ``"per_state"``: the authors' public code (``DSE.wd2``): ``v_{s,a}`` is the unbiased
      variance of the means across the M policies at state ``s``, plus 1e-8, plus (with
      ``include_std``, their ``alpha = 1``) the unbiased variance of the stds. Scale-free at each
      state: for M = 2 any two policies that differ in every action dimension are exactly
      ``exp(-1)`` similar, however small the difference (see docs/implementation_details.md).

    Both are invariant to rescaling any action dimension. Each ``K(s)`` is a Gaussian kernel on
    rescaled vectors ``(mean / sqrt(v), std / sqrt(v))``, hence PSD, and so is their mean.
    """
    _check_population("means", means)
    if stds.shape != means.shape:
        raise ValueError(f"stds shape {tuple(stds.shape)} must equal means shape {tuple(means.shape)}")
    if normalization not in NORMALIZATIONS:
        raise ValueError(f"unknown normalization {normalization!r}; expected one of {NORMALIZATIONS}")
    action_dim = means.shape[-1]
    with torch.no_grad():
        if normalization == "pooled":
            flat_means = means.reshape(-1, action_dim)
            variance = flat_means.var(dim=0, unbiased=False) + stds.reshape(-1, action_dim).square().mean(dim=0)
            variance = variance.clamp_min(VARIANCE_FLOOR)
        else:
            # unbiased as torch.var's default in the public code; M = 1 (no spread) would be NaN
            correction = 1 if means.shape[0] > 1 else 0
            variance = means.var(dim=0, correction=correction) + VARIANCE_FLOOR  # (S, A)
            if include_std:
                variance = variance + stds.var(dim=0, correction=correction)
    squared = (means.unsqueeze(1) - means.unsqueeze(0)).square()  # (M, M, S, A)
    if include_std:
        squared = squared + (stds.unsqueeze(1) - stds.unsqueeze(0)).square()
    exponent = (squared / variance).sum(-1) / (2.0 * action_dim)  # (M, M, S)
    kernel = torch.exp(-exponent).mean(-1)
    return _symmetrise_unit_diagonal(kernel)


def _symmetrise_unit_diagonal(kernel: torch.Tensor) -> torch.Tensor:
    """Remove float asymmetry and pin the diagonal to exactly 1 (self-similarity)."""
    kernel = 0.5 * (kernel + kernel.transpose(0, 1))
    eye = torch.eye(kernel.shape[0], dtype=torch.bool, device=kernel.device)
    return torch.where(eye, torch.ones_like(kernel), kernel)


def _check_kernel(kernel: torch.Tensor, beta: float) -> None:
    if not isinstance(beta, int | float) or isinstance(beta, bool) or not 0.0 < float(beta) < 1.0:
        raise ValueError(f"beta must be a number in the open interval (0, 1), got {beta!r}")
    if kernel.dim() != 2 or kernel.shape[0] != kernel.shape[1] or kernel.shape[0] == 0:
        raise ValueError(f"K must be a non-empty square matrix, got shape {tuple(kernel.shape)}")
    if not torch.isfinite(kernel).all():
        raise ValueError("K contains NaN or infinite entries")


def surrogate_logdet_bound(size: int, beta: float) -> float:
    """Lemma: ``log det(beta K + (1 - beta) I) >= log((1 - beta + M beta) (1 - beta)^(M - 1))``.

    Reached when all M policies are identical (K is all ones).
    """
    return math.log(1.0 - beta + size * beta) + (size - 1) * math.log(1.0 - beta)


def surrogate_logdet(kernel: torch.Tensor, beta: float) -> torch.Tensor:
    """``log det(beta K + (1 - beta) I)`` from the diagonal of its Cholesky factor.

    Differentiable; finite with a finite gradient when ``K`` is singular (copied agents),
    because the surrogate is positive definite for any PSD ``K`` with unit diagonal. Rounding
    can put the value a hair under the lemma's bound; it is lifted onto the bound with the
    gradient passed straight through. Raises ValueError for ``beta`` outside (0, 1), a
    non-square ``K``, or a ``K`` so far from PSD that the surrogate has no Cholesky factor.
    """
    _check_kernel(kernel, beta)
    size = kernel.shape[0]
    symmetric = 0.5 * (kernel + kernel.transpose(0, 1))
    eye = torch.eye(size, dtype=kernel.dtype, device=kernel.device)
    surrogate = beta * symmetric + (1.0 - beta) * eye
    factor, info = torch.linalg.cholesky_ex(surrogate)
    if int(info) != 0:
        raise ValueError("beta*K + (1-beta)*I is not positive definite: K is not a PSD similarity kernel")
    logdet = 2.0 * torch.log(torch.diagonal(factor)).sum()
    bound = surrogate_logdet_bound(size, beta)
    lifted = logdet.clamp_min(bound)
    return logdet + (lifted - logdet).detach()


def surrogate_det(kernel: torch.Tensor, beta: float) -> torch.Tensor:
    """``det(beta K + (1 - beta) I)``, the paper's auxiliary-phase objective ``J_D``."""
    return torch.exp(surrogate_logdet(kernel, beta))


#: what a diversity phase can maximise (``DiversityConfig.objective``)
OBJECTIVES = ("det", "logdet")


def surrogate_objective(objective: str, kernel: torch.Tensor, beta: float) -> torch.Tensor:
    """Dispatch on the config's objective: ``"det"`` -> :func:`surrogate_det`, ``"logdet"`` ->
    :func:`surrogate_logdet`. Same maximisers; the det's gradient is ``det`` times the log-det's,
    so it shrinks with the determinant (tiny near copies, where Adam's epsilon then matters)."""
    if objective == "det":
        return surrogate_det(kernel, beta)
    if objective == "logdet":
        return surrogate_logdet(kernel, beta)
    raise ValueError(f"unknown objective {objective!r}; expected one of {OBJECTIVES}")


def population_kernel(
    kind: str,
    *,
    probs: torch.Tensor | None = None,
    means: torch.Tensor | None = None,
    stds: torch.Tensor | None = None,
    include_std: bool = True,
    normalization: str = "pooled",
) -> torch.Tensor:
    """Dispatch on the config's kernel name: ``"jsd"`` needs ``probs``; ``"w2"`` means and stds
    (and uses ``include_std`` and ``normalization``, see :func:`kernel_matrix_gaussian`)."""
    if normalization not in NORMALIZATIONS:
        raise ValueError(f"unknown normalization {normalization!r}; expected one of {NORMALIZATIONS}")
    if kind == "jsd":
        if probs is None:
            raise ValueError("the jsd kernel needs action probabilities")
        return kernel_matrix_categorical(probs)
    if kind == "w2":
        if means is None or stds is None:
            raise ValueError("the w2 kernel needs action means and stds")
        return kernel_matrix_gaussian(means, stds, include_std=include_std, normalization=normalization)
    raise ValueError(f"unknown kernel {kind!r}; expected 'jsd' or 'w2'")


def mean_pairwise_distance(actions: torch.Tensor) -> torch.Tensor:
    """``(M, S, A)`` action means (or probabilities) -> the mean over pairs ``i < j`` and states of
    ``||a_i(s) - a_j(s)||_2``: how far apart the policies act, in the action space's own units (a
    diagnostic next to det, which the per-state normaliser makes scale-free)."""
    _check_population("actions", actions)
    count = actions.shape[0]
    if count < 2:
        return actions.new_zeros(())
    rows, cols = torch.triu_indices(count, count, offset=1)
    return (actions[rows] - actions[cols]).norm(dim=-1).mean()
