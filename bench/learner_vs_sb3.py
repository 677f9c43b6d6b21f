"""Learning: our PPO and Stable-Baselines3's PPO side by side on Hopper-v5, same hyperparameters
(ours, from configs/mujoco/hopper-ppo.yaml, given to both), same steps, several seeds.

    python bench/learner_vs_sb3.py [--steps 300000 --seeds 0 1 --jobs 2]

Both are evaluated the same way (10 deterministic episodes on a fresh env, frozen observation
statistics) every ``--eval-every`` env steps. Prints the mean evaluation return of each at equal
steps and the ratio ours / SB3; writes the curves to runs/bench/learner_vs_sb3.{csv,png}.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]


def _job(args: tuple[str, int, int, int, str]) -> tuple[str, int, list[tuple[int, float]]]:
    kind, seed, steps, eval_every, config_path = args
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    torch.set_num_threads(1)
    from sb3_reference import evaluate_sb3, make_sb3

    from pdo.config.loader import load_config
    from pdo.learner.factory import make_learner

    config = load_config(config_path, [f"budget.env_steps_per_learner={steps}", f"seed={seed}"])
    curve = []
    if kind == "ours":
        learner = make_learner(config, seed)
        next_eval = eval_every
        while learner.env_steps < steps:
            learner.train_iteration()
            if learner.env_steps >= next_eval or learner.env_steps >= steps:
                curve.append((learner.env_steps, learner.evaluate(seed=10_000).fitness))
                next_eval += eval_every
        learner.close()
    else:
        model = make_sb3(config, seed)
        done = 0
        while done < steps:
            chunk = min(eval_every, steps - done)
            model.learn(chunk, reset_num_timesteps=done == 0)
            done = model.num_timesteps
            curve.append((done, evaluate_sb3(model, config, config.env.eval_episodes, seed=10_000)))
    return kind, seed, curve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs/mujoco/hopper-ppo.yaml"))
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--eval-every", type=int, default=20_480)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "runs/bench")
    args = parser.parse_args()
    jobs = [(kind, seed, args.steps, args.eval_every, args.config)
            for seed in args.seeds for kind in ("ours", "sb3")]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = pool.map(_job, jobs)
    curves: dict[str, dict[int, list[float]]] = {"ours": {}, "sb3": {}}
    for kind, _, curve in results:
        for step, value in curve:
            # SB3 rounds to its rollout size too; align both on the evaluation grid
            key = round(step / args.eval_every) * args.eval_every
            curves[kind].setdefault(key, []).append(value)
    grid = sorted(set(curves["ours"]) & set(curves["sb3"]))
    table = Table(title=f"Hopper-v5 evaluation return (10 deterministic episodes), seeds {args.seeds}")
    for column in ("env steps", "ours mean", "ours per seed", "SB3 mean", "SB3 per seed", "ours / SB3"):
        table.add_column(column, justify="right")
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "learner_vs_sb3.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["env_steps", "ours_mean", "sb3_mean", "ours", "sb3"])
        for step in grid:
            ours, sb3 = curves["ours"][step], curves["sb3"][step]
            ratio = np.mean(ours) / np.mean(sb3) if np.mean(sb3) > 0 else float("nan")
            ours_text, sb3_text = " ".join(f"{v:.0f}" for v in ours), " ".join(f"{v:.0f}" for v in sb3)
            table.add_row(str(step), f"{np.mean(ours):.0f}", ours_text, f"{np.mean(sb3):.0f}", sb3_text,
                          f"{ratio:.2f}")
            writer.writerow([step, np.mean(ours), np.mean(sb3), ours_text, sb3_text])
    Console().print(table)
    _plot(args.out, grid, curves)


def _plot(out: Path, grid: list[int], curves) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 4))
    for kind, label in (("ours", "PDO learner (PPO)"), ("sb3", "Stable-Baselines3 PPO")):
        mean = np.array([np.mean(curves[kind][s]) for s in grid])
        spread = np.array([np.std(curves[kind][s]) for s in grid])
        axes.plot(grid, mean, label=label)
        axes.fill_between(grid, mean - spread, mean + spread, alpha=0.2)
    axes.set_xlabel("env steps")
    axes.set_ylabel("evaluation return")
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(out / "learner_vs_sb3.png", dpi=120)


if __name__ == "__main__":
    main()
