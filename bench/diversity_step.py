"""Micro-benchmark: one diversity step (kernel + surrogate determinant + backward + Adam step)
through M policy networks on 256 states, for M = 2, 5, 10, 20, 50.

Prints milliseconds per step, the split between forward and backward, and the growth against
M = 2 measured in the same run (with M/2 and (M/2)^2 for reference: the networks cost O(M),
the kernel O(M^2 S A), the Cholesky O(M^3)).

    python bench/diversity_step.py [--obs-dim 11 --action-dim 3 --hidden 64 64 --repeats 30]
"""

from __future__ import annotations

import argparse
import time

import torch
from rich.console import Console
from rich.table import Table

from pdo.agent.nets import GaussianPolicy, population_outputs
from pdo.algorithms.diversity import kernel_matrix_gaussian, surrogate_logdet


def time_step(m: int, args: argparse.Namespace) -> tuple[float, float]:
    """Median seconds of (forward, forward + backward + optimiser step)."""
    torch.manual_seed(m)
    policies = [GaussianPolicy(args.obs_dim, args.action_dim, args.hidden) for _ in range(m)]
    optimiser = torch.optim.Adam([p for pol in policies for p in pol.parameters()], lr=3e-4)
    obs = torch.randn(m, args.states, args.obs_dim)  # each agent's own normalised view

    def forward():
        means, stds = population_outputs(policies, obs)
        return surrogate_logdet(kernel_matrix_gaussian(means, stds, include_std=True), 0.99)

    forwards, totals = [], []
    for repeat in range(args.repeats + 3):
        start = time.perf_counter()
        loss = -forward()
        middle = time.perf_counter()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        end = time.perf_counter()
        if repeat >= 3:  # warm-up
            forwards.append(middle - start)
            totals.append(end - start)
    return sorted(forwards)[len(forwards) // 2], sorted(totals)[len(totals) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--obs-dim", type=int, default=11)
    parser.add_argument("--action-dim", type=int, default=3)
    parser.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--states", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--sizes", type=int, nargs="+", default=[2, 5, 10, 20, 50])
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    table = Table(
        title=f"One diversity step: {args.states} states, MLP {args.hidden}, obs {args.obs_dim}, "
        f"actions {args.action_dim}, {args.threads} thread(s)"
    )
    for column in ("M", "forward ms", "step ms", "per agent ms", "vs M=2", "M/2", "(M/2)^2"):
        table.add_column(column, justify="right")
    baseline = None
    for m in args.sizes:
        forward, total = time_step(m, args)
        baseline = baseline or total
        ratio = m / args.sizes[0]
        table.add_row(
            str(m), f"{forward * 1e3:.2f}", f"{total * 1e3:.2f}", f"{total * 1e3 / m:.3f}",
            f"{total / baseline:.2f}x", f"{ratio:.1f}", f"{ratio**2:.1f}",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
