"""What an experiment costs: a learner's measured rate on one core, with its evaluations, and the
experiment's env steps, core-hours and wall time projected from it.

    python bench/experiment_compute.py configs/experiments/*.yaml [--iterations 10]
        [--checkpoint RUN_DIR/checkpoints/best.safetensors] [--cores 2 16 64] [--lockstep-efficiency 0.67]

For each task and learner algorithm of the experiments: the training rate (env steps per second
over ``--iterations`` policy iterations after one warm-up, one torch thread) and the time of one
evaluation (``env.eval_episodes`` episodes) of the untrained agent and, with ``--checkpoint``,
of a trained dogfight agent, whose episodes last the whole 3000 steps. Each run's rate adds one
evaluation every ``eval_interval`` iterations of its own config (the trained one's for runs of
1M steps or more, see ``run_rate``). The projection assumes every learner of every run gets one
core at that rate (a DvD-method learner at ``--lockstep-efficiency`` of it, the lockstep's
measured slowdown) and that the service's own processes fit beside them: a lower bound on the
wall time.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table

from pdo.config import BANDIT_METHODS
from pdo.experiments.spec import load_spec, plan
from pdo.learner.factory import make_learner
from pdo.learner.state import load_checkpoint, load_learner_state


def measure(config, iterations: int, checkpoint: Path | None) -> dict[str, float]:
    """Training steps/s, and the seconds of one evaluation: untrained, and trained (``checkpoint``)."""
    learner = make_learner(config, seed=0)
    learner.train_iteration()  # warm-up
    start, steps = time.perf_counter(), learner.env_steps
    for _ in range(iterations):
        learner.train_iteration()
    out = {"train": (learner.env_steps - steps) / (time.perf_counter() - start)}
    for name, path in (("untrained", None), ("trained", checkpoint)):
        if name == "trained":
            if path is None:
                break
            load_learner_state(learner, load_checkpoint(path))
        start = time.perf_counter()
        evaluation = learner.evaluate()
        out[f"eval_s_{name}"], out[f"eval_steps_{name}"] = time.perf_counter() - start, float(sum(evaluation.lengths))
    learner.close()
    return out


def run_rate(config, m: dict[str, float]) -> float:
    """A learner's steps/s with its evaluations at its own rhythm: a trained agent's evaluation for
    runs of 1M steps or more (their agents fly whole episodes most of the run), else an untrained's."""
    trained = config.budget.env_steps_per_learner >= 1_000_000 and "eval_s_trained" in m
    eval_s = m["eval_s_trained" if trained else "eval_s_untrained"]
    round_steps = config.env.num_envs * config.learner.ppo.num_steps * config.learner.eval_interval
    return round_steps / (round_steps / m["train"] + eval_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", type=Path, nargs="+", help="experiment files (rates: once per task and algo)")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--checkpoint", type=Path, help="a trained dogfight agent whose evaluations to time")
    parser.add_argument("--cores", type=int, nargs="+", default=[2, 16, 64])
    parser.add_argument("--lockstep-efficiency", type=float, default=0.67,
                        help="a DvD-method learner's rate against PDO's (docs/benchmarks.md: 0.67 at M = 2)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    plans = [plan(load_spec(spec), spec.resolve().parent) for spec in args.specs]
    groups: dict[tuple, object] = {}  # one measured config per task, learner algorithm and env
    for the_plan in plans:
        for run in the_plan.runs:
            config = run.resolve()
            groups.setdefault((run.task, config.learner.algo, config.env.id), config)
    console = Console()
    rates = Table(title="one learner on one core")
    for column in ("task", "algo", "train steps/s", "eval s (env steps): untrained", "trained"):
        rates.add_column(column, justify="left" if column in ("task", "algo") else "right")
    measured = {}
    for key, config in groups.items():
        task, algo, _ = key
        checkpoint = args.checkpoint if config.env.id == "pdo/Dogfight-v0" else None
        m = measured[key] = measure(config, args.iterations, checkpoint)
        trained = (f"{m['eval_s_trained']:.1f} ({m['eval_steps_trained']:.0f})" if "eval_s_trained" in m else "-")
        rates.add_row(task, algo, f"{m['train']:.0f}", f"{m['eval_s_untrained']:.1f} ({m['eval_steps_untrained']:.0f})",
                      trained)
    console.print(rates)
    for the_plan in plans:
        learner_seconds, total_steps = 0.0, 0
        for run in the_plan.runs:
            config = run.resolve()
            rate = run_rate(config, measured[(run.task, config.learner.algo, config.env.id)])
            if config.method in BANDIT_METHODS:
                rate *= args.lockstep_efficiency
            steps = config.population * config.budget.env_steps_per_learner
            total_steps += steps
            learner_seconds += steps / rate
        projection = Table(title=f"{the_plan.spec.name}: {len(the_plan.runs)} runs, {total_steps / 1e6:.1f}M env steps")
        projection.add_column("cores", justify="right")
        projection.add_column("core-hours", justify="right")
        projection.add_column("wall time (perfect scaling)", justify="right")
        for cores in args.cores:
            projection.add_row(str(cores), f"{learner_seconds / 3600:.1f}", f"{learner_seconds / cores / 3600:.2f} h")
        console.print(projection)


if __name__ == "__main__":
    main()
