"""Why the dogfight's vector env is slower than one env: the learner's SyncVectorEnv (same-step
autoreset) at N = 1 to 32 envs against a single env, same random red actions, in the same run;
each N also without the per-step infos (a wrapper that drops them) to see what merging them costs.

    python bench/dogfight_vector.py [--steps 2400 --repeats 3]

Each env holds two JSBSim FDMs. The last column steps N bare FDM pairs in turn, nothing else: if
it falls with N as the env rate does, the vector env loses to the memory of more FDMs (the cache),
not to Python.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table

import pdo.envs  # noqa: F401  (registers pdo/Dogfight-v0)
from pdo.envs.dogfight.aircraft import Aircraft, InitialCondition


class StepInfoDropped(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, reward, terminated, truncated, {}


def single_rate(actions: np.ndarray) -> float:
    env = gym.make("pdo/Dogfight-v0")
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = len(actions) / (time.perf_counter() - start)
    env.close()
    return rate


def vector_rate(n: int, actions: np.ndarray, drop_infos: bool) -> float:
    def make():
        env = gym.make("pdo/Dogfight-v0")
        return StepInfoDropped(env) if drop_infos else env

    env = gym.vector.SyncVectorEnv([make for _ in range(n)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env.reset(seed=0)
    batches = actions[: len(actions) // n * n].reshape(-1, n, 4)
    start = time.perf_counter()
    for batch in batches:
        env.step(batch)
    rate = batches.shape[0] * n / (time.perf_counter() - start)
    env.close()
    return rate


def bare_rate(n: int, calls: int) -> float:
    """Paired JSBSim run() calls per second for n (red, blue) pairs stepped in turn, as n envs are:
    the flight dynamics alone, so a fall with n is the memory of more FDMs, not Python."""
    pairs = [(Aircraft(InitialCondition(0.0, 0.0, 6000.0, 0.0, 250.0), (0.0, 0.0)),
              Aircraft(InitialCondition(3000.0, 0.0, 6000.0, 180.0, 250.0), (0.0, 0.0))) for _ in range(n)]
    runs = [(red.fdm.run, blue.fdm.run) for red, blue in pairs]
    rounds = max(1, calls // (6 * n))
    start = time.perf_counter()
    for _ in range(rounds):
        for red_run, blue_run in runs:  # one env step of each, as the env steps it: decimation 6, each FDM in a row
            for _ in range(6):
                red_run()
            for _ in range(6):
                blue_run()
    return rounds * 6 * n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2400)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    args = parser.parse_args()
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (args.steps, 4))
    single = max(single_rate(actions) for _ in range(args.repeats))
    bare_one = max(bare_rate(1, 6 * args.steps) for _ in range(args.repeats))
    table = Table(title=f"Dogfight vector env, {args.steps} env steps, random red, best of {args.repeats}")
    for column in ("envs", "steps/s", "ratio to one env", "steps/s without step infos", "ratio",
                   "bare JSBSim pairs in turn: ratio to one pair"):
        table.add_column(column, justify="right")
    table.add_row("one env, no vector (baseline)", f"{single:.0f}", "1.00", "", "", "1.00")
    for n in args.sizes:
        with_infos = max(vector_rate(n, actions, False) for _ in range(args.repeats))
        without = max(vector_rate(n, actions, True) for _ in range(args.repeats))
        bare = max(bare_rate(n, 6 * args.steps) for _ in range(args.repeats))
        table.add_row(f"SyncVectorEnv x {n}", f"{with_infos:.0f}", f"{with_infos / single:.2f}", f"{without:.0f}",
                      f"{without / single:.2f}", f"{bare / bare_one:.2f}")
    Console().print(table)


if __name__ == "__main__":
    main()
