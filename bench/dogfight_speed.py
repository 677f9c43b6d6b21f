"""Dogfight env throughput against the bare flight dynamics, measured in the same run.

    python bench/dogfight_speed.py [--steps 5000]

Bare: the same number of paired (red + blue) JSBSim ``run()`` calls, nothing else. Env: full
``step`` with random red actions and the expert flying blue, at decimation 6. Target: the env
reaches at least 0.85 of (bare paired rate / decimation). A reset builds two JSBSim FDMs (an FDM
reset in place does not replay bit for bit), so the table also shows the rate without them, and the
env's own Python a step: inferred from the two rates, and measured directly (the step's time less
the time inside JSBSim's ``run()``), for the evaluation env and the training env. Target: under 30 us.
The same Python with ``run()`` a no-op (warm caches) shows how much of it is cache misses left by the
flight dynamics; a bare row with each FDM's runs in a row shows what the env's order gains.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.aircraft import Aircraft, InitialCondition
from pdo.envs.dogfight.env import DogfightEnv

#: the training env's kwargs of configs/dogfight/_base.yaml
TRAINING = {"reward_mode": "shaped", "w_attack": 1.0, "w_defend": 1.0, "w_boundary": 1.0, "offensive_start_share": 0.25}


def bare_paired_rate(calls: int, in_a_row: int = 1) -> float:
    """Paired run() calls per second: red and blue in turn (the limit), or each FDM ``in_a_row``
    times before the other (how the env steps them since issue 30: decimation in a row)."""
    red = Aircraft(InitialCondition(0.0, 0.0, 6000.0, 0.0, 250.0), (0.0, 0.0))
    blue = Aircraft(InitialCondition(3000.0, 0.0, 6000.0, 180.0, 250.0), (0.0, 0.0))
    red_run, blue_run = red.fdm.run, blue.fdm.run
    rounds = calls // in_a_row
    start = time.perf_counter()
    for _ in range(rounds):
        for _ in range(in_a_row):
            red_run()
        for _ in range(in_a_row):
            blue_run()
    return rounds * in_a_row / (time.perf_counter() - start)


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


class _TimedRun:
    """An FDM whose ``run`` is timed: the env's step reads ``aircraft.fdm.run`` once a step."""

    def __init__(self, fdm, spent: list[float]) -> None:
        self._fdm, self._spent = fdm, spent

    def run(self) -> bool:
        start = time.perf_counter()
        result = self._fdm.run()
        self._spent[0] += time.perf_counter() - start
        return result

    def __getattr__(self, name: str):
        return getattr(self._fdm, name)


class _IdleRun:
    def run(self) -> bool:
        return True


def _wrapper_cost(calls: int = 200_000) -> float:
    """Seconds a timed ``run`` adds outside its own timing window (the call, the attribute lookups)."""
    spent = [0.0]
    run = _TimedRun(_IdleRun(), spent).run
    start = time.perf_counter()
    for _ in range(calls):
        run()
    return (time.perf_counter() - start - spent[0]) / calls


def python_us_per_step(steps: int, decimation: int, **kwargs) -> float:
    """The env's own Python a step, measured: step time less the time inside JSBSim's ``run()`` (and
    less the timing wrapper's cost outside its window; the lookup inside it counts as JSBSim's, so
    this reads up to about 1 us low), resets not counted. Random red at a third of full
    deflection, so that episodes last."""
    env = DogfightEnv(decimation=decimation, **kwargs)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (steps, 4)) * 0.3
    spent, stepping = [0.0], 0.0

    def timed_reset() -> None:
        env.reset(seed=0) if not stepping else env.reset()
        for aircraft in (env._red, env._blue):
            aircraft.fdm = _TimedRun(aircraft.fdm, spent)

    timed_reset()
    for action in actions:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        stepping += time.perf_counter() - start
        if terminated or truncated:
            timed_reset()
    overhead = 2 * decimation * _wrapper_cost()
    return 1e6 * ((stepping - spent[0]) / steps - overhead)


def warm_python_us_per_step(steps: int, decimation: int, **kwargs) -> float:
    """The env's Python a step with JSBSim's ``run()`` a no-op: the same code on a frozen state, with
    nothing between two steps to evict it from the caches. Against :func:`python_us_per_step` this
    shows how much of the env's Python is its code and how much the cache misses that the flight
    dynamics' runs cause. 100 real steps first, so the state is mid-flight."""
    env = DogfightEnv(decimation=decimation, max_steps=100 + steps + 1, **kwargs)
    env.reset(seed=0)
    action = np.array([0.05, -0.1, 0.1, 0.0])
    for _ in range(100):
        env.step(action)
    env._red.fdm, env._blue.fdm = _IdleRun(), _IdleRun()
    start = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    return 1e6 * (time.perf_counter() - start) / steps - 2 * decimation * 1e6 * _idle_call_cost()


def _idle_call_cost(calls: int = 200_000) -> float:
    run = _IdleRun().run
    start = time.perf_counter()
    for _ in range(calls):
        run()
    return (time.perf_counter() - start) / calls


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
    in_a_row = max(bare_paired_rate(args.steps * args.decimation, args.decimation) for _ in range(args.repeats))
    table.add_row(f"bare, each FDM {args.decimation} runs in a row (the env's order), / decimation",
                  f"{in_a_row / args.decimation:.0f}", f"{in_a_row / bare:.2f}", "")
    table.add_row(f"env steps, random red, expert blue ({resets} resets)", f"{rate:.0f}", f"{rate / limit:.2f}",
                  ">= 0.85")
    table.add_row("the same, without the time in reset", f"{rate_stepping:.0f}", f"{rate_stepping / limit:.2f}", "")
    table.add_row(f"reset: ms each ({resets}), share of the time", f"{1e3 * in_reset / max(resets, 1):.1f}",
                  f"{in_reset * rate / args.steps:.2f}", "")
    table.add_row("the env's Python a step, inferred: 1 / (the rate without reset) - decimation / bare",
                  f"{1e6 * (1 / rate_stepping - args.decimation / bare):.1f} us", "", "")
    for label, kwargs in (("evaluation (reward_mode eval)", {"reward_mode": "eval"}),
                          ("training (configs/dogfight: shaped, dense terms)", TRAINING)):
        measured = min(python_us_per_step(args.steps, args.decimation, **kwargs) for _ in range(args.repeats))
        table.add_row(f"the env's Python a step, measured, {label}", f"{measured:.1f} us", "", "< 30 us")
        warm = min(warm_python_us_per_step(args.steps, args.decimation, **kwargs) for _ in range(args.repeats))
        table.add_row(f"  the same code with run() a no-op (warm caches), {label}", f"{warm:.1f} us", "", "")
    Console().print(table)


if __name__ == "__main__":
    main()
