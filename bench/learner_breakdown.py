"""Where one learner's time goes: env steps, policy and value forwards, the rest of the rollout,
the update and the evaluation (amortised over its interval), with the whole loop against SB3's at
the same hyperparameters in the same run.

    python bench/learner_breakdown.py [--config configs/dogfight/ppo.yaml --iterations 10]
                                      [--set learner.ppo.compile=true]

The learner is the one `pdo train` builds; the parts are timed by wrapping its vector env's
`step`, its policy's `sample` and its value net's `forward` while it collects (instance
attributes, so nothing in the learner changes). "The rest of the rollout" is everything else in
`collect_rollout`: observation normalisation, reward scaling, the truncation bootstrap, the
numpy/torch conversions and GAE. The evaluation is one `learner.evaluate()` (the config's
episodes), charged at 1 / `eval_interval` per iteration as training charges it. One torch thread,
one process: the rates are per core.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import torch
from learner_speed import sb3 as sb3_rate
from rich.console import Console
from rich.table import Table

from pdo.config.loader import load_config
from pdo.learner.factory import make_learner

ROOT = Path(__file__).resolve().parents[1]


def timed(function, totals: dict[str, float], name: str):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter() - start
    return wrapper


def breakdown(config, iterations: int) -> tuple[dict[str, float], int]:
    """Seconds per iteration of each part, and the env steps of one evaluation."""
    learner = make_learner(config, seed=0)
    learner.train_iteration()  # warm-up (with compile: the compilation)
    totals: dict[str, float] = defaultdict(float)
    learner.envs.step = timed(learner.envs.step, totals, "env")
    learner.policy.sample = timed(learner.policy.sample, totals, "forward")
    rollout_value = timed(learner.value.forward, totals, "forward")
    for _ in range(iterations):
        learner._anneal()
        learner.value.forward = rollout_value  # only the rollout's value calls count as forwards
        start = time.perf_counter()
        rollout = learner.collect_rollout()
        totals["rollout"] += time.perf_counter() - start
        del learner.value.forward
        start = time.perf_counter()
        learner.update(rollout)
        totals["update"] += time.perf_counter() - start
    start = time.perf_counter()
    evaluation = learner.evaluate()
    totals["evaluation"] = (time.perf_counter() - start) * iterations / config.learner.eval_interval
    learner.close()
    parts = {
        "env steps": totals["env"],
        "policy and value forwards": totals["forward"],
        "rest of the rollout": totals["rollout"] - totals["env"] - totals["forward"],
        "update": totals["update"],
        "evaluation (amortised)": totals["evaluation"],
    }
    return {name: seconds / iterations for name, seconds in parts.items()}, sum(evaluation.lengths)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs/dogfight/ppo.yaml"))
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field (repeatable); SB3 gets the same hyperparameters")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = load_config(args.config, ["budget.env_steps_per_learner=100000000", *args.set])
    parts, eval_steps = breakdown(config, args.iterations)
    sb3 = sb3_rate(config, args.iterations)
    batch = config.rollout_batch_size
    training = sum(seconds for name, seconds in parts.items() if not name.startswith("evaluation"))
    total = sum(parts.values())
    shape = f"{config.env.num_envs} envs x {config.learner.ppo.num_steps} steps"
    table = Table(title=f"{config.env.id}: {shape}, MLP {config.learner.ppo.hidden_sizes}, {args.iterations} "
                  f"iterations, evaluation {eval_steps} steps every {config.learner.eval_interval} iterations")
    for column in ("part", "ms per iteration", "share", "us per env step"):
        table.add_column(column, justify="right")
    for name, seconds in parts.items():
        table.add_row(name, f"{1e3 * seconds:.0f}", f"{seconds / total:.0%}", f"{1e6 * seconds / batch:.0f}")
    Console().print(table)
    rates = Table(title="Training env steps per second, one core")
    for column in ("measure", "env steps/s", "ratio to SB3"):
        rates.add_column(column, justify="right")
    rates.add_row("SB3 PPO whole loop, no evaluation (baseline)", f"{sb3:.0f}", "1.00")
    rates.add_row("ours whole loop, no evaluation", f"{batch / training:.0f}", f"{batch / training / sb3:.2f}")
    rates.add_row("ours with evaluation", f"{batch / total:.0f}", f"{batch / total / sb3:.2f}")
    rates.add_row("env steps alone (the ceiling)", f"{batch / parts['env steps']:.0f}",
                  f"{batch / parts['env steps'] / sb3:.2f}")
    Console().print(rates)


if __name__ == "__main__":
    main()
