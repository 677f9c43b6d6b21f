"""The figures of ``pdo report``, thin: arrays in, a PNG out (the numbers come from report_tables)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

DPI = 110


@dataclass
class Line:
    label: str
    x: Sequence[float]
    y: Sequence[float]
    std: Sequence[float] | None = None  # a +-1 std band where finite
    steps: bool = True  # a step function (each value held until the next x); else points joined, marked
    colour_of: str | None = None  # lines with the same key share a colour (default: the label)
    dashed: bool = False


@dataclass
class Panel:
    title: str
    xlabel: str
    ylabel: str
    lines: list[Line] = field(default_factory=list)
    note: str = ""  # written in the panel when it has no lines
    yscale: str = "linear"  # "log" for values that span decades (gradient norms); non-positive values not drawn


def _colours(labels: Sequence[str]) -> dict[str, tuple]:
    cmap = plt.get_cmap("tab10")
    return {label: cmap(i % 10) for i, label in enumerate(dict.fromkeys(labels))}


def panels_figure(panels: Sequence[Panel], path: Path, columns: int = 4, title: str = "") -> Path:
    """One axes per panel, each line with its +-1 std band; a label keeps its colour across panels."""
    columns = max(1, min(columns, len(panels)))
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False)
    colours = _colours([line.colour_of or line.label for p in panels for line in p.lines])
    for ax, panel in zip(axes.flat, panels, strict=False):
        for line in panel.lines:
            x, y = np.asarray(line.x, float), np.asarray(line.y, float)
            colour = colours[line.colour_of or line.label]
            ax.plot(x, y, "--" if line.dashed else "-", color=colour, label=line.label,
                    marker=None if line.steps else "o", markersize=4,
                    drawstyle="steps-post" if line.steps else "default")
            if line.std is not None:
                s = np.asarray(line.std, float)
                ok = np.isfinite(s)
                if panel.yscale == "log":  # a band reaching 0 has no place on a log axis: left out there
                    ok &= y - s > 0
                if ok.any() and line.steps:
                    ax.fill_between(x, np.where(ok, y - s, np.nan), np.where(ok, y + s, np.nan), color=colour,
                                    alpha=0.2, linewidth=0, step="post")
                elif ok.any():  # separate points: error bars
                    ax.errorbar(x[ok], y[ok], yerr=s[ok], fmt="none", ecolor=colour, capsize=3, alpha=0.7)
        if not panel.lines and panel.note:
            ax.text(0.5, 0.5, panel.note, ha="center", va="center", transform=ax.transAxes, fontsize=8, wrap=True)
        if panel.lines and panel.yscale != "linear":
            ax.set_yscale(panel.yscale, nonpositive="mask")
        ax.set_title(panel.title, fontsize=10)
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel(panel.ylabel)
        ax.grid(alpha=0.3)
        if panel.lines:
            ax.legend(fontsize=7)
    return _finish(figure, axes, len(panels), title, path)


def archives_figure(images: Sequence[np.ndarray], titles: Sequence[str], limits: tuple[float, float], path: Path,
                    xlabel: str, ylabel: str) -> Path:
    """The archives side by side on one colour scale (``limits``), empty cells blank."""
    count = len(images)
    columns = min(count, 5)
    rows = math.ceil(count / columns)
    wide = all(im.shape[0] == 1 for im in images)
    figure, axes = plt.subplots(rows, columns, figsize=(3.3 * columns + 1, (1.6 if wide else 3.2) * rows + 0.6),
                                squeeze=False)
    image = None
    for ax, im, title in zip(axes.flat, images, titles, strict=False):
        image = ax.imshow(im, cmap="viridis", origin="upper", vmin=limits[0], vmax=limits[1], aspect="auto")
        ax.set_title(title, fontsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(ylabel if not wide else "", fontsize=8)
        if wide:
            ax.set_yticks([])
    for ax in list(axes.flat)[count:]:
        ax.set_visible(False)
    if image is not None:
        figure.colorbar(image, ax=axes.ravel().tolist(), label="fitness", shrink=0.9)
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)
    return Path(path)


def compose(images: Sequence[Path], path: Path, columns: int = 2) -> Path:
    """PNG files as one picture (the trajectories' four 3-D pictures, each with its own title)."""
    columns = max(1, min(columns, len(images)))
    rows = math.ceil(len(images) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(6 * columns, 5.2 * rows), squeeze=False)
    for ax, image in zip(axes.flat, images, strict=False):
        ax.imshow(plt.imread(image))
        ax.axis("off")
    for ax in list(axes.flat)[len(images):]:
        ax.set_visible(False)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return Path(path)


@dataclass
class ProfilePanel:
    title: str  # the metric
    taus: Sequence[float]
    curves: dict  # method -> fraction of runs above each tau (report_stats.Profile)
    low: dict
    high: dict
    note: str = "no finished run"


def profiles_figure(panels: Sequence[ProfilePanel], path: Path, columns: int = 3, title: str = "") -> Path:
    """rliable's performance profiles, a panel per metric, each with its 95% bands; a method keeps its
    colour across panels."""
    from rliable import plot_utils

    columns = max(1, min(columns, len(panels)))
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.4 * columns, 3.6 * rows), squeeze=False)
    colours = _colours([name for p in panels for name in p.curves])
    for ax, panel in zip(axes.flat, panels, strict=False):
        if panel.curves:
            bands = {k: (panel.low[k], panel.high[k]) for k in panel.curves}
            plot_utils.plot_performance_profiles(panel.curves, np.asarray(panel.taus, float), bands, ax=ax,
                                                 colors={k: colours[k] for k in panel.curves},
                                                 xlabel="threshold tau", ylabel="fraction of runs > tau",
                                                 labelsize=9, ticklabelsize=8, wrect=4, hrect=4)
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, panel.note, ha="center", va="center", transform=ax.transAxes, fontsize=8)
        ax.set_title(panel.title, fontsize=10)
    return _finish(figure, axes, len(panels), title, path)


def _finish(figure, axes, used: int, title: str | None, path: Path) -> Path:
    """Hide the grid's unused axes, title the figure, save it and let it go."""
    for ax in list(axes.flat)[used:]:
        ax.set_visible(False)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return Path(path)
