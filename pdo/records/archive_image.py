"""The archive as a picture: an elite listing in, RGB pixels out (pure: no process, no file).

A MAP-Elites grid is a heatmap of each cell's elite fitness, empty cells blank (white); a fitness
priority queue is a bar chart of its elites' fitness, fittest first, coloured by origin (reward
learner or diversity phase). The coordinator draws one each round for TensorBoard and
``archive-live.png`` (``coordinator/live_archive.py``); ``pdo/records/tb_scalars.py`` writes it.

The figure has a fixed layout (no ``tight_layout``, which draws it twice), so one picture costs
a single Agg draw and a PNG encode.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

#: the TensorBoard tag of each archive kind's picture
TAGS = {"grid": "archive/heatmap", "priority": "archive/fitness"}
#: bar colours of the priority archive's elites by origin
ORIGIN_COLOURS = {"reward": "#4c72b0", "diversity": "#dd8452"}
WIDTH_PX, HEIGHT_PX, DPI = 640, 440, 100


@dataclass(frozen=True)
class ArchivePicture:
    pixels: np.ndarray  # (height, width, 3) uint8
    #: where the grid (or the bars' axes) lies in ``pixels``: left, top, right, bottom, rows from the top
    plot_box: tuple[int, int, int, int]
    tag: str


def _plain(listing: Any) -> Mapping[str, Any]:
    """An ``EliteListing`` or its JSON form (what ``request_json`` returns) as one mapping."""
    return listing.model_dump() if hasattr(listing, "model_dump") else listing


def grid_values(listing: Any) -> np.ndarray | None:
    """A grid archive's elite fitness per cell as a 2-D array, NaN where a cell is empty; None for
    other archives. A 1-D grid is one row; more than two dims fold into ``dims[0]`` rows."""
    listing = _plain(listing)
    dims = listing.get("dims")
    if listing.get("kind") != "grid" or not dims:
        return None
    flat = np.full(math.prod(dims), np.nan)
    for elite in listing.get("elites", ()):
        if elite.get("cell") is not None and 0 <= elite["cell"] < flat.size:
            flat[elite["cell"]] = elite["fitness"]
    return flat.reshape(1, -1) if len(dims) == 1 else flat.reshape(dims[0], -1)


def archive_picture(listing: Any, heading: str = "") -> ArchivePicture:
    """The picture of ``listing`` (an ``EliteListing`` or its JSON dict); ``heading`` starts its title
    (the coordinator's round and env steps)."""
    listing = _plain(listing)
    kind = listing.get("kind", "priority")
    figure = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0.11, 0.13, 0.66, 0.75))
    grid = grid_values(listing)
    if grid is not None:
        title = _heatmap(figure, axes, grid, listing["dims"])
    else:
        title = _bars(axes, list(listing.get("elites", ())))
    axes.set_title(f"{heading}: {title}" if heading else title, fontsize=10)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    height = pixels.shape[0]
    box = axes.get_window_extent()
    plot_box = (round(box.x0), round(height - box.y1), round(box.x1), round(height - box.y0))
    return ArchivePicture(pixels=pixels, plot_box=plot_box, tag=TAGS.get(kind, TAGS["priority"]))


def _heatmap(figure: Figure, axes, grid: np.ndarray, dims: list[int]) -> str:
    filled = np.isfinite(grid)
    # an empty archive has no colour range of its own; any will do, every cell is blank
    low, high = (float(grid[filled].min()), float(grid[filled].max())) if filled.any() else (0.0, 1.0)
    if low == high:
        low, high = low - 0.5, high + 0.5
    image = axes.imshow(grid, cmap="viridis", origin="upper", aspect="auto", interpolation="nearest",
                        vmin=low, vmax=high)  # NaN (an empty cell) is drawn transparent: the white face
    colourbar = figure.add_axes((0.8, 0.13, 0.03, 0.75))
    figure.colorbar(image, cax=colourbar, label="elite fitness")
    if len(dims) == 1:
        axes.set_xlabel("descriptor bin")
        axes.set_yticks([])
    else:
        axes.set_xlabel("descriptor 2 bin" if len(dims) == 2 else "descriptor bins 2.. (flattened)")
        axes.set_ylabel("descriptor 1 bin")
    best = f", best {high:.4g}" if filled.any() else ""
    return f"{int(filled.sum())} of {grid.size} cells{best}"


def _bars(axes, elites: list[Mapping[str, Any]]) -> str:
    elites = sorted(elites, key=lambda e: e["fitness"], reverse=True)
    if not elites:
        axes.text(0.5, 0.5, "no elites yet", ha="center", va="center", transform=axes.transAxes)
        axes.set_xticks([])
        axes.set_yticks([])
        return "0 elites"
    fitness = [e["fitness"] for e in elites]
    colours = [ORIGIN_COLOURS.get(e.get("origin", "reward"), ORIGIN_COLOURS["reward"]) for e in elites]
    axes.bar(range(len(elites)), fitness, width=0.8 if len(elites) < 100 else 1.0, color=colours, linewidth=0)
    axes.set_xlim(-0.5, len(elites) - 0.5)
    axes.axhline(0.0, color="0.4", linewidth=0.6)
    axes.set_xlabel("elite, fittest first")
    axes.set_ylabel("fitness")
    handles = [Patch(color=colour, label=origin) for origin, colour in ORIGIN_COLOURS.items()]
    axes.legend(handles=handles, loc="upper right", fontsize=8, frameon=False)
    axes.set_axisbelow(True)  # grid lines behind the bars
    axes.grid(axis="y", alpha=0.3)
    return f"{len(elites)} elites, best {fitness[0]:.4g}"


def png_bytes(pixels: np.ndarray) -> bytes:
    """RGB pixels -> PNG (pillow, which matplotlib depends on); fast compression: a picture a round."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels, "RGB").save(buffer, format="PNG", compress_level=3)
    return buffer.getvalue()
