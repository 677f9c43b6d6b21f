"""Figures written next to a run's metrics (matplotlib, no display needed)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read_csv_columns(path: str | Path, columns: Sequence[str]) -> dict[str, list[float]]:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {c: [float(r[c]) for r in rows if r.get(c) not in (None, "")] for c in columns}


def plot_learning_curve(csv_path: str | Path, png_path: str | Path, title: str = "") -> Path:
    """Evaluation return against env steps, from a metrics CSV with ``env_steps, eval_return``."""
    data = read_csv_columns(csv_path, ["env_steps", "eval_return"])
    figure, axes = plt.subplots(figsize=(6, 4))
    axes.plot(data["env_steps"], data["eval_return"], marker="o", markersize=3)
    axes.set_xlabel("env steps")
    axes.set_ylabel("evaluation return (deterministic)")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(png_path, dpi=120)
    plt.close(figure)
    return Path(png_path)
