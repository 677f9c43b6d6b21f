"""Does stepping each env for a segment in a row keep its FDMs in cache? (issue 30, item 2)

    python bench/dogfight_env_major.py [--envs 16 --segments 1 8 32 256 --steps 4096 --repeats 3]

The learner's vector env steps its 16 envs in turn, one step each: every env step then finds its
two FDMs (about 0.5 MB of heap each, against 512 KB of L2 a core here) evicted by the other 15
envs'. Here the same envs take the same random actions in env-major segments: env 0 for
``segment`` steps, then env 1, and so on (segment 1 is the vector env's order). One env alone is
the baseline. Episodes that end are reset in place of their env; resets are timed separately and
left out of the rates, so only the stepping compares.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.env import DogfightEnv


def rate(envs: list[DogfightEnv], segment: int, steps: int, actions: np.ndarray) -> float:
    """Env steps per second, resets not counted, with every env taking ``steps // len(envs)`` steps."""
    per_env = steps // len(envs)
    stepping, done = 0.0, [0] * len(envs)
    while min(done) < per_env:
        for index, env in enumerate(envs):
            todo = min(segment, per_env - done[index])
            start = time.perf_counter()
            for k in range(todo):
                _, _, terminated, truncated, _ = env.step(actions[(done[index] + k) % len(actions)])
                if terminated or truncated:
                    stepping += time.perf_counter() - start
                    env.reset()
                    start = time.perf_counter()
            stepping += time.perf_counter() - start
            done[index] += todo
    return per_env * len(envs) / stepping


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--segments", type=int, nargs="+", default=[1, 8, 32, 256])
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (997, 4)) * 0.3  # episodes that last
    fleet = [DogfightEnv() for _ in range(args.envs)]
    for seed, env in enumerate(fleet):
        env.reset(seed=seed)
    alone = fleet[:1]
    rows = [("one env (baseline)", max(rate(alone, 1, args.steps // 4, actions) for _ in range(args.repeats)))]
    for segment in args.segments:
        label = f"{args.envs} envs, segments of {segment}" + (" (the vector env's order)" if segment == 1 else "")
        rows.append((label, max(rate(fleet, segment, args.steps, actions) for _ in range(args.repeats))))
    table = Table(title=f"Dogfight env steps/s, {args.steps} steps, best of {args.repeats}")
    for column in ("order", "steps/s", "ratio to one env"):
        table.add_column(column, justify="right")
    for label, value in rows:
        table.add_row(label, f"{value:.0f}", f"{value / rows[0][1]:.2f}")
    Console().print(table)


if __name__ == "__main__":
    main()
