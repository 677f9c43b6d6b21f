"""Throughput of the learner: whole training loop vs Stable-Baselines3 (same hyperparameters,
same run), and the rollout phase alone vs the bare vector env stepped with random actions.

    python bench/learner_speed.py [--config configs/mujoco/hopper-ppo.yaml --iterations 20]

Targets: whole loop >= 1.5x SB3 (issue 14; 1.2x before); rollout >= 0.6x the bare env rate.
A third side runs ours with the minibatch loss compiled (``learner.ppo.compile``, torch.compile);
its first iteration, which compiles, is reported apart and left out of the rate.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table
from sb3_reference import make_sb3

from pdo.config.loader import load_config
from pdo.learner.factory import make_learner
from pdo.learner.ppo import make_vector_env

ROOT = Path(__file__).resolve().parents[1]


def bare_env_rate(config, vector_steps: int) -> float:
    env = make_vector_env(config, config.env.num_envs, seed=0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(vector_steps):
        env.step(env.action_space.sample())
    rate = vector_steps * config.env.num_envs / (time.perf_counter() - start)
    env.close()
    return rate


def ours(config, iterations: int) -> tuple[float, float, float]:
    learner = make_learner(config, seed=0)
    start = time.perf_counter()
    learner.train_iteration()  # warm-up (with compile: the compilation)
    first = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(iterations):
        learner.train_iteration()
    whole = iterations * config.rollout_batch_size / (time.perf_counter() - start)
    start = time.perf_counter()
    for _ in range(iterations):
        learner.collect_rollout()
    rollout = iterations * config.rollout_batch_size / (time.perf_counter() - start)
    learner.close()
    return whole, rollout, first


def sb3(config, iterations: int) -> float:
    model = make_sb3(config, seed=0)
    model.learn(config.rollout_batch_size)  # warm-up
    start = time.perf_counter()
    model.learn(iterations * config.rollout_batch_size, reset_num_timesteps=False)
    return iterations * config.rollout_batch_size / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs/mujoco/hopper-ppo.yaml"))
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2, help="alternate ours/SB3 this many times")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = load_config(args.config, ["budget.env_steps_per_learner=100000000"])
    bare = bare_env_rate(config, 20 * config.learner.ppo.num_steps)
    compiled = config.model_copy(deep=True)
    compiled.learner.ppo.compile = True
    runs = [(ours(config, args.iterations), sb3(config, args.iterations), ours(compiled, args.iterations))
            for _ in range(args.repeats)]
    best_whole = max(r[0][0] for r in runs)
    best_rollout = max(r[0][1] for r in runs)
    best_sb3 = max(r[1] for r in runs)
    best_compiled = max(r[2][0] for r in runs)
    shape = f"{config.env.num_envs} envs x {config.learner.ppo.num_steps} steps"
    table = Table(title=f"{config.env.id}: {shape}, MLP {config.learner.ppo.hidden_sizes}, "
                  f"1 torch thread (best of {args.repeats})")
    for column in ("measure", "env steps/s", "ratio", "target"):
        table.add_column(column, justify="right")
    table.add_row("SB3 PPO whole loop (baseline)", f"{best_sb3:.0f}", "1.00", "")
    table.add_row("ours whole loop", f"{best_whole:.0f}", f"{best_whole / best_sb3:.2f}", ">= 1.5")
    table.add_row("ours whole loop, compiled loss", f"{best_compiled:.0f}", f"{best_compiled / best_sb3:.2f}",
                  ">= 1.5")
    table.add_row("bare vector env, random actions (baseline)", f"{bare:.0f}", "1.00", "")
    table.add_row("ours rollout phase", f"{best_rollout:.0f}", f"{best_rollout / bare:.2f}", ">= 0.6")
    firsts = ", ".join(f"{r[2][2]:.1f}" for r in runs)
    table.caption = f"compiled: the first iteration (compiling) took {firsts} s, not counted in the rate"
    Console().print(table)


if __name__ == "__main__":
    main()
