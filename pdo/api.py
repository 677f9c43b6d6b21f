"""The Python API: ``pdo.run(config, mode=...)`` and ``pdo.load_run(run_dir)``.

    import pdo
    summary = pdo.run("configs/smoke/pdo-pendulum.yaml", mode="serial")   # one process, reproducible
    record = pdo.load_run(summary.run_dir)
    record.archive.stats(), record.metrics[-1]

``mode="processes"`` is the service: the coordinator hosts the Zenoh router and starts the
archive, the learners and the diversifier as processes. ``mode="serial"`` runs the same role
classes in this process over the in-process transport, one round at a time (Algorithm 1 in
``pdo.coordinator.serial``): no port, no subprocess, and the same config and seed give the same
archive. The role packages are imported only when called, so ``import pdo`` stays light.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pdo.config import RunConfig
from pdo.config.loader import load_config, resolve_config
from pdo.config.methods import method_row
from pdo.records.run_dir import CONFIG, RunDir
from pdo.records.runlog import read_rows
from pdo.records.summary import Summary

if TYPE_CHECKING:
    from pdo.archive_service import Archive

Mode = Literal["processes", "serial"]
MODES: tuple[str, ...] = ("processes", "serial")


def run(config: RunConfig | str | Path | dict | None = None, mode: Mode = "processes", *,
        overrides: Sequence[str] = (), run_dir: str | Path | None = None, local_learners: bool = True,
        local_services: bool = True, max_restarts: int = 3, stop: threading.Event | None = None,
        console: Any = None, resume: bool = False, shared_run_dir: bool = False) -> Summary:
    """Run one experiment to its budget and return its :class:`Summary` (also in ``summary.json``).

    ``stop`` ends the run early (the CLI sets it on SIGINT/SIGTERM). ``local_learners`` and
    ``local_services`` (processes mode only): False leaves those roles to ``pdo worker`` on
    other hosts. ``resume`` (processes mode): continue the run in ``run_dir`` after its coordinator
    died, from its archive, its learners' checkpoints and its ``rounds.csv``. ``shared_run_dir``: the
    workers of other hosts see ``run_dir`` (a Slurm job's shared filesystem) and log in with the run's
    credentials from it (``pdo worker --shared-run-dir``, deploy/slurm/).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    from pdo.config.user_packages import check_task

    resolved = resolve_config(config, overrides)
    # env.packages imported here, before any role is built: serial mode's roles share this
    # process; a missing module, env id or descriptor is refused before anything starts
    check_task(resolved.env)
    if not method_row(resolved.method).serial and mode == "serial":
        raise ValueError(f"method {resolved.method} trains its learners in a minibatch lockstep, which needs them "
                         "running at once: use mode='processes'")
    directory = Path(run_dir) if run_dir is not None else Path(resolved.logging.output_dir) / resolved.run_id
    stop = stop or threading.Event()
    if mode == "serial":
        from pdo.coordinator.serial import run_serial

        return run_serial(resolved, directory, stop=stop, console=console)
    from pdo.coordinator.run import Coordinator

    coordinator = Coordinator(resolved, directory, local_learners=local_learners, max_restarts=max_restarts,
                              console=console, local_services=local_services, resume=resume,
                              shared_run_dir=shared_run_dir)
    try:
        return coordinator.run(stop)
    finally:
        coordinator.close()


@dataclass
class RunRecord:
    """A run directory read back: its config, summary, archive and metrics rows."""

    run_dir: Path
    config: RunConfig
    summary: Summary | None
    archive: Archive | None
    metrics: list[dict[str, str]]
    rounds: list[dict[str, str]]


def load_run(run_dir: str | Path) -> RunRecord:
    """Read a finished (or interrupted) run: the archive as its snapshot plus journal say, and the CSVs."""
    from pdo.archive_service.book import ArchiveBook

    paths = RunDir(run_dir)
    if not paths.is_run():
        raise FileNotFoundError(f"{paths.root} is not a run directory (no {CONFIG})")
    config = load_config(paths.config)
    summary = Summary.load(paths.root) if paths.summary.exists() else None
    archive = ArchiveBook.read(config.archive, paths.archive) if paths.archive.exists() else None
    return RunRecord(run_dir=paths.root, config=config, summary=summary, archive=archive,
                     metrics=read_rows(paths.metrics), rounds=read_rows(paths.rounds))
