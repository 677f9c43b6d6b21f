"""Dogfight learning curves from `pdo train` run directories: evaluation return and the shares of
evaluation episodes in which red left the arena, blue left it, or red was locked out, against env
steps.

    python bench/dogfight_learning.py runs/dogfight-ppo-before runs/dogfight-ppo-after \
        [--labels before after] [--out docs/figures/dogfight-ppo-learning.png]

Reads each run's ``metrics.csv`` (its ``endings`` column: ``cause:count`` per evaluation, from the
env's ``info["termination"]``), prints one table row per evaluation and draws both curves.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from rich.console import Console
from rich.table import Table


def read_curve(run_dir: Path) -> list[tuple[int, float, float, float, float]]:
    """(env steps, evaluation return, shares of episodes ending red_out_of_bounds, red_locked_out
    and blue_out_of_bounds) per evaluation."""
    with (run_dir / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    curve = []
    for row in rows:
        endings = dict(item.split(":") for item in (row.get("endings") or "").split())
        total = sum(int(v) for v in endings.values())
        out = int(endings.get("red_out_of_bounds", 0)) / total if total else float("nan")
        locked = int(endings.get("red_locked_out", 0)) / total if total else float("nan")
        blue_out = int(endings.get("blue_out_of_bounds", 0)) / total if total else float("nan")
        curve.append((int(row["env_steps"]), float(row["eval_return"]), out, locked, blue_out))
    return curve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--labels", nargs="+")
    parser.add_argument("--out", type=Path, default=Path("runs/bench/dogfight-ppo-learning.png"))
    args = parser.parse_args()
    labels = args.labels or [run.name for run in args.runs]
    curves = {label: read_curve(run) for label, run in zip(labels, args.runs, strict=True)}
    table = Table(title="Dogfight PPO: evaluation return (10 deterministic episodes) and red's exits")
    for column in ("run", "env steps", "eval return", "red left the arena", "red locked out", "blue left the arena"):
        table.add_column(column, justify="right")
    for label, curve in curves.items():
        for steps, value, out, locked, blue_out in curve:
            table.add_row(label, str(steps), f"{value:.1f}", f"{out:.0%}", f"{locked:.0%}", f"{blue_out:.0%}")
    Console(width=120).print(table)
    figure, (top, middle, bottom, blue) = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
    for label, curve in curves.items():
        steps = [c[0] for c in curve]
        top.plot(steps, [c[1] for c in curve], marker="o", markersize=3, label=label)
        middle.plot(steps, [c[2] for c in curve], marker="o", markersize=3, label=label)
        bottom.plot(steps, [c[3] for c in curve], marker="o", markersize=3, label=label)
        blue.plot(steps, [c[4] for c in curve], marker="o", markersize=3, label=label)
    top.set_ylabel("evaluation return")
    top.axhline(0.0, color="grey", linewidth=0.8)
    middle.set_ylabel("red left the arena")
    bottom.set_ylabel("red locked out\n(blue locked it 1000 steps)")
    blue.set_ylabel("blue left the arena\n(no penalty to red)")
    blue.set_xlabel("env steps")
    for axes in (middle, bottom, blue):
        axes.set_ylim(-0.05, 1.05)
    for axes in (top, middle, bottom, blue):
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7, loc="best")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=120)
    Console().print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
