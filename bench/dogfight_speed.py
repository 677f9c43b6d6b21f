"""Dogfight env throughput against the bare flight dynamics, measured in the same run.

    python bench/dogfight_speed.py [--steps 5000]

Bare: the same number of paired (red + blue) JSBSim ``run()`` calls, nothing else. Env: full
``step`` with random red actions and the expert flying blue, at decimation 6. Target: the env
reaches at least 0.85 of (bare paired rate / decimation). A reset builds two JSBSim FDMs (an FDM
reset in place does not replay bit for bit), so the table also shows the rate without them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.aircraft import Aircraft, InitialCondition
from pdo.envs.dogfight.env import DogfightEnv


def bare_paired_rate(calls: int) -> float:
    red = Aircraft(InitialCondition(0.0, 0.0, 6000.0, 0.0, 250.0), (0.0, 0.0))
    blue = Aircraft(InitialCondition(3000.0, 0.0, 6000.0, 180.0, 250.0), (0.0, 0.0))
    start = time.perf_counter()
    for _ in range(calls):
        red.run()
        blue.run()
    return calls / (time.perf_counter() - start)


def env_rate(steps: int, decimation: int) -> tuple[float, float, int]:
    """Env steps per second with and without the time spent in ``reset`` (each builds two FDMs)."""
    env = DogfightEnv(decimation=decimation)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (steps, 4))
    env.reset(seed=0)
    resets, in_reset = 0, 0.0
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            before = time.perf_counter()
            env.reset()
            in_reset += time.perf_counter() - before
            resets += 1
    elapsed = time.perf_counter() - start
    return steps / elapsed, steps / (elapsed - in_reset), resets, in_reset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--decimation", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    bare = max(bare_paired_rate(args.steps * args.decimation) for _ in range(args.repeats))
    runs = [env_rate(args.steps, args.decimation) for _ in range(args.repeats)]
    rate, rate_stepping, resets, in_reset = max(runs)
    limit = bare / args.decimation
    table = Table(title=f"Dogfight: {args.steps} steps, decimation {args.decimation}, best of {args.repeats}")
    for column in ("measure", "per second", "ratio to bare / decimation", "target"):
        table.add_column(column, justify="right")
    table.add_row("bare paired JSBSim run() calls (baseline)", f"{bare:.0f}", "", "")
    table.add_row("bare / decimation (the physical limit)", f"{limit:.0f}", "1.00", "")
    table.add_row(f"env steps, random red, expert blue ({resets} resets)", f"{rate:.0f}", f"{rate / limit:.2f}",
                  ">= 0.85")
    table.add_row("the same, without the time in reset", f"{rate_stepping:.0f}", f"{rate_stepping / limit:.2f}", "")
    table.add_row(f"reset: ms each ({resets}), share of the time", f"{1e3 * in_reset / max(resets, 1):.1f}",
                  f"{in_reset * rate / args.steps:.2f}", "")
    Console().print(table)


if __name__ == "__main__":
    main()
