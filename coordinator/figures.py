"""The run's figures: archive heatmap (the paper's Fig. "archives") and the metric curves."""

from __future__ import annotations

import contextlib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pdo.records.plots import read_csv_columns


def archive_heatmap(listing: dict, path: Path) -> Path | None:
    """Fitness of each cell of a 1-D or 2-D grid archive (empty cells blank); None for other archives."""
    dims = listing.get("dims")
    if listing.get("kind") != "grid" or not dims or len(dims) > 2:
        return None
    dims = list(dims) if len(dims) == 2 else [1, dims[0]]
    grid = np.full(dims, np.nan)
    for elite in listing["elites"]:
        grid[np.unravel_index(elite["cell"], dims)] = elite["fitness"]
    figure, axes = plt.subplots(figsize=(5.5, 4.5))
    image = axes.imshow(grid, cmap="viridis", origin="upper")
    axes.set_xlabel("descriptor 2 bin (dogfight: roll)")
    axes.set_ylabel("descriptor 1 bin (dogfight: elevator)")
    figure.colorbar(image, ax=axes, label="fitness")
    axes.set_title(f"archive: {int(np.isfinite(grid).sum())} of {grid.size} cells")
    figure.tight_layout()
    _save(figure, path)
    return path


def metric_curves(csv_path: Path, path: Path) -> Path:
    """Best/mean/min archive fitness, coverage and QD-score against wall time."""
    data = read_csv_columns(csv_path, ["elapsed_s", "max_fitness", "mean_fitness", "min_fitness", "coverage",
                                       "qd_score", "qd_score_raw", "qd_score_min"])
    figure, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for key in ("max_fitness", "mean_fitness", "min_fitness"):
        if data[key]:
            axes[0].plot(data["elapsed_s"][-len(data[key]):], data[key], label=key.split("_")[0])
    axes[0].set_title("archive fitness")
    axes[0].legend()
    axes[1].plot(data["elapsed_s"], data["coverage"])
    axes[1].set_title("coverage")
    # the footnote's two readings of "offset by minimum rewards": archive.qd_offset, or the archive's own minimum
    for key, label in (("qd_score", "fixed offset"), ("qd_score_min", "archive-min offset"), ("qd_score_raw", "raw")):
        if data.get(key):
            axes[2].plot(data["elapsed_s"][-len(data[key]):], data[key], label=label)
    axes[2].set_title("QD-score")
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("seconds")
        ax.grid(alpha=0.3)
    figure.tight_layout()
    _save(figure, path)
    return path


def _save(figure: plt.Figure, path: Path) -> None:
    """Save and close ``figure``; on an OSError (a full disk) the partial file is removed, the error raised."""
    try:
        figure.savefig(path, dpi=120)
    except OSError:
        with contextlib.suppress(OSError):
            Path(path).unlink(missing_ok=True)
        raise
    finally:
        plt.close(figure)
