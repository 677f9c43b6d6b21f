"""What both runners write about a run besides its roles' own files: metrics.csv's rows, the phase
diagnostics, the figures at the end and the summary's table (pure of transport: the serial runner
imports it without Zenoh)."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

from rich.table import Table

from pdo.config import RunConfig
from pdo.records.files import shown_path
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog, read_rows
from pdo.records.summary import Summary
from pdo.wire.protocol import DIAGNOSTICS, ArchiveStatsReply, DiversifierStatus

from .figures import archive_heatmap, metric_curves

log = logging.getLogger(__name__)
METRICS = ("elapsed_s", "num_elites", "coverage", "qd_score", "qd_score_raw", "qd_score_min", "max_fitness",
           "mean_fitness", "min_fitness", "num_submissions", "num_inserted", "min_learner_steps", "rounds",
           "exploitations", "diversity_phases", "lambda", "bandit_reward", *DIAGNOSTICS)
ARCHIVE_SCALARS = ("num_elites", "coverage", "qd_score", "qd_score_raw", "qd_score_min", "max_fitness", "mean_fitness",
                   "min_fitness")


def open_metrics(config: RunConfig, run_dir: Path) -> RunLog:
    """metrics.csv, and the archive's figures as TensorBoard scalars keyed by the slowest learner's env steps."""
    paths = RunDir(run_dir)
    return RunLog(paths.metrics, METRICS, paths.tb if config.logging.tensorboard else None,
                  scalars=ARCHIVE_SCALARS, tb_prefix="archive")


def previous_elapsed(metrics_csv: Path) -> float:
    """The elapsed seconds of the last row of an earlier session's metrics.csv (0 if none)."""
    rows = read_rows(metrics_csv)
    try:
        return max(0.0, float(rows[-1]["elapsed_s"])) if rows else 0.0
    except (KeyError, ValueError, TypeError):  # TypeError: a torn last row reads None
        return 0.0


def phase_diagnostics(status: DiversifierStatus | None) -> dict[str, float]:
    """Issue 25's diagnostic for PDO: the last diversity phase's det, log det (after), action distance
    (after) and mean gradient norm; PDO has no reward term in its phase, so no reward_grad_norm."""
    if status is None or status.logdet_after is None:
        return {}
    row = {"det": math.exp(status.logdet_after), "logdet": status.logdet_after}
    if status.distance_after is not None:
        row["action_distance"] = status.distance_after
    if status.grad_norm is not None:
        row["diversity_grad_norm"] = status.grad_norm
    return row


def metrics_row(started: float, steps: dict[int, int], rounds: int, exploitations: int, phases: int,
                stats: ArchiveStatsReply | None, bandit: dict | None = None,
                diagnostics: dict[str, float] | None = None) -> dict:
    """One row of metrics.csv; ``bandit``: the DvD methods' ``lambda`` and ``bandit_reward``;
    ``diagnostics``: the lockstep hub's means since the last row, or the last phase's."""
    return {"elapsed_s": f"{time.time() - started:.3f}", "min_learner_steps": min(steps.values(), default=0),
            "rounds": rounds, "exploitations": exploitations, "diversity_phases": phases, **(bandit or {}),
            **(stats.model_dump() if stats else {}),
            **{k: f"{v:.6g}" for k, v in (diagnostics or {}).items()}}


def finish_figures(run_dir: Path, listing: dict | None) -> list[str]:
    """The run's figures that were saved; one that cannot be (a full disk) is logged and left out, so
    the summary is written all the same."""
    paths = RunDir(run_dir)
    figures = [_figure(metric_curves, paths.metrics, paths.metrics_png)]
    if listing is not None:
        figures.append(_figure(archive_heatmap, listing, paths.archive_png))
    return [shown_path(f) for f in figures if f is not None]


def _figure(draw, *args) -> Path | None:
    try:
        return draw(*args)
    except OSError as exc:
        log.warning("figure %s not saved: %s", args[-1], exc)
        return None


def summary_table(summary: Summary) -> Table:
    table = Table(title=f"PDO run {summary.run_id} ({summary.mode}) finished in {summary.wall_s:.0f} s")
    table.add_column("metric")
    table.add_column("value", justify="right")
    stats = summary.stats.model_dump() if summary.stats else {}
    for key in ("num_elites", "coverage", "qd_score", "qd_score_raw", "qd_score_min", "max_fitness", "num_submissions",
                "num_inserted"):
        value = stats.get(key)
        table.add_row(key, "-" if value is None else f"{value:.3f}" if isinstance(value, float) else str(value))
    for key in ("rounds", "exploitations", "diversity_phases_due", "diversity_phases"):
        table.add_row(key, str(getattr(summary, key)))
    table.add_row("run directory", summary.run_dir)
    for figure in summary.figures:
        table.add_row("figure", figure)
    return table
