"""``pdo-train``: one learner alone (PPO or PPG) with progress, TensorBoard, CSV and checkpoints.

    pdo-train configs/mujoco/hopper-ppo.yaml [--set budget.env_steps_per_learner=300000]
    pdo-train configs/mujoco/hopper-ppo.yaml --resume      # continue from the last checkpoint

The run directory (``logging.output_dir / run_id`` unless ``--run-dir``) holds the resolved
``config.yaml``, ``metrics.csv`` (env steps, wall time, evaluation return, descriptor, the
policy's mean log std at each evaluation), TensorBoard scalars under ``tb/`` (each iteration's
losses, entropy, KL, gradient norms of the loss terms, mean log std, steps per second),
``checkpoints/last.safetensors`` and ``best.safetensors``, and ``learning_curve.png``. A
resumed run restores the full learner state; its env copies start fresh episodes.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from pdo.config import RunConfig
from pdo.config.loader import save_config
from pdo.learner.factory import make_learner
from pdo.learner.ppo import PPOLearner
from pdo.learner.state import checkpoint_file, learner_state, load_checkpoint, load_learner_state, save_checkpoint
from pdo.records.plots import plot_learning_curve
from pdo.records.run_dir import TrainDir
from pdo.records.runlog import RunLog

#: ``log_std``: the policy's mean log std at the evaluation, empty for a discrete policy
CSV_FIELDS = ("env_steps", "iteration", "wall_time", "eval_return", "eval_return_std", "descriptor", "endings",
              "log_std", "counters")
WALL_TIME_KEY = "train.wall_time"


def train(config: RunConfig, run_dir: Path, resume: bool = False, console: Console | None = None) -> dict:
    """Train one learner to its budget; returns the final evaluation and throughput."""
    console = console or Console()
    torch.set_num_threads(config.learner.torch_threads)
    paths = TrainDir(run_dir)
    checkpoints = paths.checkpoints
    last = checkpoint_file(paths.last)  # an older run's last.pdoc too
    if last is not None and not resume:
        raise SystemExit(f"{run_dir} already holds a checkpoint: pass --resume, or choose another --run-dir")
    checkpoints.mkdir(parents=True, exist_ok=True)
    save_config(config, paths.config)
    learner = make_learner(config, config.seed_for("learner", 0))
    wall_offset, best = 0.0, -np.inf
    if resume:
        if last is None:
            raise SystemExit(f"{run_dir} holds no checkpoint to resume ({paths.last.relative_to(paths.root)})")
        state = load_checkpoint(last)
        wall_offset = float(state.pop(WALL_TIME_KEY, 0.0))
        load_learner_state(learner, state)
        console.print(f"resumed from {last} at {learner.env_steps} env steps")
    logger = RunLog(paths.metrics, CSV_FIELDS, paths.tb if config.logging.tensorboard else None)
    budget = config.budget.env_steps_per_learner
    started = time.perf_counter()
    first_steps = learner.env_steps
    evaluation = None
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
               TextColumn("{task.fields[status]}")]
    with Progress(*columns, console=console, disable=not config.logging.progress) as progress:
        task = progress.add_task(config.run_id, total=budget, completed=learner.env_steps, status="")
        while learner.env_steps < budget:
            rollout, stats = learner.train_iteration()
            elapsed = time.perf_counter() - started
            fps = (learner.env_steps - first_steps) / max(elapsed, 1e-9)
            scalars = {f"learner/{k}": v for k, v in stats.items()} | {"learner/fps": fps}
            if rollout.episode_returns:
                scalars["learner/episode_return"] = float(np.mean(rollout.episode_returns))
            logger.scalars(scalars, learner.env_steps)
            done = learner.env_steps >= budget
            if learner.iteration % config.learner.eval_interval == 0 or done:
                evaluation = learner.evaluate()
                best = _record(learner, evaluation, logger, paths, wall_offset + elapsed, best)
            last = f"eval {evaluation.fitness:.1f}" if evaluation else "eval -"
            progress.update(task, completed=learner.env_steps, status=f"{fps:.0f} steps/s  {last}")
    logger.close()
    learner.close()
    plot_learning_curve(logger.path, paths.learning_curve, title=config.run_id)
    return {"env_steps": learner.env_steps, "eval_return": evaluation.fitness if evaluation else None,
            "steps_per_s": (learner.env_steps - first_steps) / max(time.perf_counter() - started, 1e-9)}


def _record(learner: PPOLearner, evaluation, logger: RunLog, paths: TrainDir, wall: float,
            best: float) -> float:
    descriptor = "" if evaluation.descriptor is None else " ".join(f"{d:.4f}" for d in evaluation.descriptor)
    logger.write({
        "env_steps": learner.env_steps, "iteration": learner.iteration, "wall_time": f"{wall:.2f}",
        "eval_return": f"{evaluation.fitness:.4f}", "eval_return_std": f"{np.std(evaluation.returns):.4f}",
        "descriptor": descriptor,
        "endings": " ".join(f"{cause}:{count}" for cause, count in sorted(evaluation.ending_counts().items())),
        "log_std": None if (log_std := learner.mean_log_std()) is None else f"{log_std:.6f}",
        # the env's episode counters (the dogfight's lock steps of red and blue), mean per episode
        "counters": " ".join(f"{name}:{value:g}" for name, value in evaluation.counters.items()),
    })
    logger.scalars({"learner/eval_return": evaluation.fitness}
                   | {f"eval/{name}": value for name, value in evaluation.counters.items()}, learner.env_steps)
    state = learner_state(learner) | {WALL_TIME_KEY: np.array(wall)}
    descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
    info = {"fitness": evaluation.fitness, "descriptor": descriptor, "step": learner.env_steps}
    save_checkpoint(state, paths.last, learner.config, info)
    if evaluation.fitness > best:
        save_checkpoint(state, paths.best, learner.config, info)
        best = evaluation.fitness
    return best


EPILOG = """\
examples:
  pdo train configs/mujoco/hopper-ppo.yaml --set budget.env_steps_per_learner=300000
  pdo train configs/mujoco/hopper-ppo.yaml --resume      continue from the last checkpoint

The run directory (logging.output_dir/run_id unless --run-dir) holds the resolved config.yaml,
metrics.csv (env steps, wall time, evaluation return, descriptor, mean log std), TensorBoard
scalars under tb/, checkpoints/last.safetensors and best.safetensors (pdo evaluate replays
them), and learning_curve.png. A resumed run restores the full learner state; its env copies
start fresh episodes."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``pdo train``."""
    from .args import add_config_arguments

    parser.epilog = EPILOG
    add_config_arguments(parser, optional=False)
    parser.add_argument("--run-dir", type=Path, help="default: logging.output_dir/run_id")
    parser.add_argument("--resume", action="store_true", help="continue from checkpoints/last.safetensors")


def command(args: argparse.Namespace) -> int:
    """``pdo train``: train to the budget, print the final evaluation."""
    from pdo.config.user_packages import check_task

    from .args import config_from_args

    config = config_from_args(args)
    try:
        check_task(config.env)  # env.packages imported; a missing env or descriptor refused by name
    except ValueError as exc:
        raise SystemExit(f"pdo train: {exc}") from None
    run_dir = args.run_dir or Path(config.logging.output_dir) / config.run_id
    console = Console()
    result = train(config, run_dir, resume=args.resume, console=console)
    final = "-" if result["eval_return"] is None else f"{result['eval_return']:.1f}"
    console.print(f"{result['env_steps']} env steps, final evaluation {final}, "
                  f"{result['steps_per_s']:.0f} steps/s; run directory {run_dir}")
    return 0


if __name__ == "__main__":  # python -m pdo.cli.train: `pdo train`
    from .app import train_alias

    raise SystemExit(train_alias())
