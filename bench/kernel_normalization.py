"""What the two variance normalisers of the w2 kernel see: surrogate log-det of M Gaussian MLP
policies (Hopper-sized by default) under ``pooled`` and ``per_state`` normalisation.

Populations: (a) fresh, independent inits; (b) near copies, one policy plus weight noise of a
fraction of each tensor's spread (the phase's copy jitter, and 100x less); (c) "trained-like":
mean head gain 1 instead of 0.01 and log std -1 +- 0.2, so means differ by O(1) against std ~0.37. Each
is also shown with every policy's offset from the population mean scaled by 0.1 and 10 at every
state, and, in a second table, after a short diversity phase (Adam on the policy weights) that
maximises the det or the log-det. Seconds on one core.

    python bench/kernel_normalization.py [--m 5 --states 256 --steps 30 --lr 1e-3 --adam-eps 1e-8]
"""

from __future__ import annotations

import argparse
import copy
import math

import torch
from rich.console import Console
from rich.table import Table

from pdo.agent.nets import GaussianPolicy, population_outputs
from pdo.algorithms.diversity import (
    kernel_matrix_gaussian,
    surrogate_logdet,
    surrogate_logdet_bound,
    surrogate_objective,
)
from pdo.diversifier.phase import COPY_JITTER

NORMALIZATIONS = ("pooled", "per_state")
SCALES = (0.1, 1.0, 10.0)


def fresh(args, seed: int) -> list[GaussianPolicy]:
    torch.manual_seed(seed)
    return [GaussianPolicy(args.obs_dim, args.action_dim, args.hidden) for _ in range(args.m)]


def near_copies(args, seed: int, noise: float) -> list[GaussianPolicy]:
    torch.manual_seed(seed)
    base = GaussianPolicy(args.obs_dim, args.action_dim, args.hidden)
    population = [base]
    for _ in range(args.m - 1):
        policy = copy.deepcopy(base)
        with torch.no_grad():
            for p in policy.parameters():
                spread = float(p.std()) if p.numel() > 1 else 0.0
                p.add_(torch.randn_like(p) * noise * spread)
        population.append(policy)
    return population


def trained_like(args, seed: int) -> list[GaussianPolicy]:
    population = fresh(args, seed)
    with torch.no_grad():
        for policy in population:
            policy.mean_head.weight.mul_(100.0)  # orthogonal gain 0.01 -> 1
            policy.log_std.copy_(-1.0 + 0.2 * torch.randn_like(policy.log_std))
    return population


def logdet(means, stds, normalization: str, beta: float, include_std: bool) -> float:
    kernel = kernel_matrix_gaussian(means, stds, include_std=include_std, normalization=normalization)
    return float(surrogate_logdet(kernel, beta))


def scaled(means: torch.Tensor, scale: float) -> torch.Tensor:
    centre = means.mean(dim=0, keepdim=True)  # per state and action dim
    return centre + scale * (means - centre)


def offset_rms(means: torch.Tensor) -> float:
    return float((means - means.mean(dim=0, keepdim=True)).square().mean().sqrt())


def phase(policies, obs, normalization: str, objective: str, args) -> tuple[float, float, float, float]:
    """Log-det and offset RMS before and after ``args.steps`` Adam steps on ``objective``."""
    policies = copy.deepcopy(policies)
    optimizer = torch.optim.Adam([p for policy in policies for p in policy.parameters()], lr=args.lr,
                                 eps=args.adam_eps)

    def value():
        means, stds = population_outputs(policies, obs)
        kernel = kernel_matrix_gaussian(means, stds, include_std=args.include_std, normalization=normalization)
        return kernel, means

    kernel, means = value()
    before, rms_before = surrogate_logdet(kernel, args.beta).item(), offset_rms(means.detach())
    for _ in range(args.steps):
        optimizer.zero_grad()
        (-surrogate_objective(objective, value()[0], args.beta)).backward()
        optimizer.step()
    kernel, means = value()
    return before, surrogate_logdet(kernel, args.beta).item(), rms_before, offset_rms(means.detach())


def cap(m: int, beta: float, c: float) -> float:
    """Log-det of the equicorrelated K with off-diagonal c (eigenvalues 1 + (M-1)c and 1 - c)."""
    return math.log(1.0 + beta * (m - 1) * c) + (m - 1) * math.log(1.0 - beta * c)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", type=int, default=5)
    parser.add_argument("--obs-dim", type=int, default=11)
    parser.add_argument("--action-dim", type=int, default=3)
    parser.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--states", type=int, default=256)
    parser.add_argument("--beta", type=float, default=0.99)
    parser.add_argument("--steps", type=int, default=30, help="Adam steps of the short phase")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate of the short phase")
    parser.add_argument("--adam-eps", type=float, default=1e-8, help="the det objective's gradient scales with "
                        "det: near the bound it is comparable to Adam's epsilon")
    parser.add_argument("--include-std", action="store_true", help="phase table: full W2 (default: means only)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed + 1000)
    obs = torch.randn(args.states, args.obs_dim)  # normalised observations

    populations = {
        "(a) fresh": fresh(args, args.seed),
        f"(b) copies+{COPY_JITTER:g}": near_copies(args, args.seed, COPY_JITTER),
        f"(b) copies+{COPY_JITTER / 100:g}": near_copies(args, args.seed, COPY_JITTER / 100),
        "(c) trained-like": trained_like(args, args.seed),
    }
    console = Console(width=150)  # the tables are wider than a default pipe
    table = Table(title=f"Surrogate log det(beta K + (1-beta) I), M={args.m}, beta={args.beta}, {args.states} "
                  f"states, MLP {args.hidden}; (d) offsets from the population mean scaled x0.1 / x1 / x10")
    table.add_column("population")
    table.add_column("std term")
    table.add_column("offset RMS", justify="right")
    table.add_column("mean std", justify="right")
    for normalization in NORMALIZATIONS:
        for scale in SCALES:
            table.add_column(f"{normalization}\nx{scale:g}", justify="right")
    with torch.no_grad():
        for name, policies in populations.items():
            means, stds = population_outputs(policies, obs)
            shared_std = bool((stds == stds[:1]).all())
            for include_std in (False,) if shared_std else (False, True):  # std term 0 for a shared std
                row = [name, "yes" if include_std else "no", f"{offset_rms(means):.2e}", f"{float(stds.mean()):.2f}"]
                for normalization in NORMALIZATIONS:
                    row += [f"{logdet(scaled(means, s), stds, normalization, args.beta, include_std):.3f}"
                            for s in SCALES]
                table.add_row(*row)
    console.print(table)
    bound = surrogate_logdet_bound(args.m, args.beta)
    console.print(
        f"copies (K = 1): {bound:.3f}; K = I: 0. Caps (mean off-diagonal of K at least c, Jensen): "
        f"per_state c = exp(-1): {cap(args.m, args.beta, math.exp(-1)):.3f}; pooled, offsets >> std, "
        f"c = exp(-M/(M-1)): {cap(args.m, args.beta, math.exp(-args.m / (args.m - 1))):.3f}"
    )

    std_term = "full W2" if args.include_std else "means only"
    phase_table = Table(title=f"Short diversity phase: {args.steps} Adam steps, lr {args.lr:g}, eps "
                        f"{args.adam_eps:g}, {std_term}; "
                        "log-det before -> after, offset RMS of the means before -> after")
    for column in ("population", "normalization", "objective", "log-det", "offset RMS"):
        phase_table.add_column(column, justify="left" if column in ("population", "normalization") else "right")
    for name, policies in populations.items():
        for normalization in NORMALIZATIONS:
            for objective in ("det", "logdet"):
                before, after, rms_before, rms_after = phase(policies, obs, normalization, objective, args)
                phase_table.add_row(name, normalization, objective, f"{before:.3f} -> {after:.3f}",
                                    f"{rms_before:.2e} -> {rms_after:.2e}")
    console.print(phase_table)


if __name__ == "__main__":
    main()
