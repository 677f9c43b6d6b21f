"""Dogfight learning curves from `pdo train` run directories: evaluation return, the shares of
evaluation episodes in which red left the arena, blue left it, or red was locked out, red's and
blue's lock steps and the policy's log std, against env steps; and a summary row per run (the
mean of the last 8 evaluations, the first evaluation above 0 with its wall time, the last
evaluation's exits and lock steps, the log std at the first and last evaluation).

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


def _number(text: str | None) -> float:
    return float(text) if text not in (None, "") else float("nan")


def read_rows(run_dir: Path) -> list[dict]:
    """Per evaluation: env steps, wall time, return, red's and blue's lock steps (mean per
    episode, the ``counters`` column; nan before it existed), log std, episodes and the endings."""
    with (run_dir / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    out = []
    for row in rows:
        endings = {k: int(v) for k, v in (item.split(":") for item in (row.get("endings") or "").split())}
        counters = {k: float(v) for k, v in (item.split(":") for item in (row.get("counters") or "").split())}
        out.append({"steps": int(row["env_steps"]), "wall": _number(row.get("wall_time")),
                    "return": float(row["eval_return"]), "red_locks": counters.get("red_lock_count", float("nan")),
                    "blue_locks": counters.get("blue_lock_count", float("nan")), "log_std": _number(row.get("log_std")),
                    "episodes": sum(endings.values()), "endings": endings})
    return out


def summary(rows: list[dict]) -> dict:
    """The issue-24 figures of one run."""
    last = rows[-1]
    wins = [r for r in rows if r["return"] > 0]
    tail = rows[-8:]
    return {"steps": last["steps"], "last8": sum(r["return"] for r in tail) / len(tail), "final": last["return"],
            "best": max(r["return"] for r in rows),
            "first_win": (wins[0]["steps"], wins[0]["wall"]) if wins else None,
            "red_out": last["endings"].get("red_out_of_bounds", 0),
            "blue_out": last["endings"].get("blue_out_of_bounds", 0),
            "episodes": last["episodes"], "red_locks": last["red_locks"], "blue_locks": last["blue_locks"],
            "log_std": (rows[0]["log_std"], last["log_std"])}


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
    rows = {label: read_rows(run) for label, run in zip(labels, args.runs, strict=True)}
    totals = Table(title="Per run: last 8 evaluations, first win, and the last evaluation")
    for column in ("run", "env steps", "last 8 (mean)", "final", "best", "first eval > 0 (steps, wall s)",
                   "red out", "blue out", "red / blue lock steps", "log std first -> last"):
        totals.add_column(column, justify="right")
    for label, run_rows in rows.items():
        s = summary(run_rows)
        win = "-" if s["first_win"] is None else f"{s['first_win'][0]}, {s['first_win'][1]:.0f}"
        totals.add_row(label, str(s["steps"]), f"{s['last8']:.1f}", f"{s['final']:.1f}", f"{s['best']:.1f}", win,
                       f"{s['red_out']}/{s['episodes']}", f"{s['blue_out']}/{s['episodes']}",
                       f"{s['red_locks']:.0f} / {s['blue_locks']:.0f}",
                       f"{s['log_std'][0]:.2f} -> {s['log_std'][1]:.2f}")
    Console(width=200).print(totals)
    figure, (top, middle, bottom, blue, locks, noise) = plt.subplots(6, 1, figsize=(7, 14), sharex=True)
    for label, curve in curves.items():
        steps = [c[0] for c in curve]
        top.plot(steps, [c[1] for c in curve], marker="o", markersize=3, label=label)
        middle.plot(steps, [c[2] for c in curve], marker="o", markersize=3, label=label)
        bottom.plot(steps, [c[3] for c in curve], marker="o", markersize=3, label=label)
        blue.plot(steps, [c[4] for c in curve], marker="o", markersize=3, label=label)
        line, = locks.plot(steps, [r["red_locks"] for r in rows[label]], marker="o", markersize=3,
                           label=f"{label}: red")
        locks.plot(steps, [r["blue_locks"] for r in rows[label]], linestyle="--", color=line.get_color(),
                   label=f"{label}: blue")
        noise.plot(steps, [r["log_std"] for r in rows[label]], marker="o", markersize=3, label=label)
    top.set_ylabel("evaluation return")
    top.axhline(0.0, color="grey", linewidth=0.8)
    middle.set_ylabel("red left the arena")
    bottom.set_ylabel("red locked out\n(blue locked it 1000 steps)")
    blue.set_ylabel("blue left the arena\n(no penalty to red)")
    locks.set_ylabel("lock steps per episode\n(red solid, blue dashed)")
    noise.set_ylabel("policy log std (mean)")
    noise.set_xlabel("env steps")
    for axes in (middle, bottom, blue):
        axes.set_ylim(-0.05, 1.05)
    for axes in (top, middle, bottom, blue, locks, noise):
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7, loc="best")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=120)
    Console().print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
