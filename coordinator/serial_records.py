"""What a serial run writes beside the archive: rounds.csv, events.csv, metrics.csv, the live picture,
its progress bar and the archive's periodic snapshots; the same files as the service's coordinator."""

from __future__ import annotations

import time
from pathlib import Path

from rich.progress import Progress

from pdo.archive_service.book import ArchiveBook
from pdo.config import RunConfig
from pdo.diversifier.local import DiversityLearner
from pdo.learner.local import LocalLearner
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog
from pdo.wire.protocol import ArchiveStatsReply, EliteInfo

from .live_archive import LiveArchive
from .round_keeper import EVENTS, ROUNDS, write_event
from .rounds import RoundSchedule
from .run_records import metrics_row, open_metrics, phase_diagnostics


class SerialRecords:
    def __init__(self, config: RunConfig, run_dir: Path, archive: ArchiveBook, population: list[LocalLearner],
                 progress: Progress) -> None:
        self.config, self.archive, self.population, self.progress = config, archive, population, progress
        self.started = time.time()
        paths = RunDir(run_dir)
        self.events = RunLog(paths.events, EVENTS)
        self.rounds = RunLog(paths.rounds, ROUNDS)
        self.metrics = open_metrics(config, run_dir)
        self.live = LiveArchive(run_dir, self.metrics)  # the archive's picture each round
        self.exploitations = 0
        self.stats: ArchiveStatsReply | None = None
        self._snapshot_at = time.monotonic()
        budget = config.population * config.budget.env_steps_per_learner
        self.task = progress.add_task(f"{config.run_id} (serial)", total=budget, archive="")

    def event(self, event: str, role: str = "", index: int | str | None = "", detail: str = "") -> None:
        write_event(self.events, event, role, index, detail)

    def round(self, row: dict) -> None:
        self.rounds.write(row)

    def exploited(self, learner: int, round_number: int, elite: EliteInfo) -> None:
        self.exploitations += 1
        self.event("exploit", "learner", learner, f"round {round_number}: {elite.id} fitness {elite.fitness:.2f}")

    def steps(self) -> dict[int, int]:
        return {learner.index: learner.learner.env_steps for learner in self.population}

    def after_round(self, schedule: RoundSchedule, diversity: DiversityLearner | None) -> None:
        """metrics.csv's row, the live picture, the progress bar; a snapshot when one is due (the journal
        holds every submission meanwhile)."""
        self.stats = self.archive.stats()
        step = min(self.steps().values(), default=0)  # the archive's TensorBoard step
        phases = diversity.phase if diversity else 0
        diagnostics = phase_diagnostics(diversity.last_status if diversity else None)
        self.metrics.write(metrics_row(self.started, self.steps(), schedule.number, self.exploitations, phases,
                                       self.stats, {"lambda": ""}, diagnostics), step=step)
        self.live.update(schedule.number, step, lambda: self.archive.listing().model_dump(mode="json"))
        best = "-" if self.stats.max_fitness is None else f"{self.stats.max_fitness:.1f}"
        self.progress.update(self.task, completed=sum(self.steps().values()),
                             archive=f"round {schedule.number}, best {best}")
        if self.archive.dirty and time.monotonic() - self._snapshot_at >= self.config.logging.snapshot_interval_s:
            self._snapshot_at = time.monotonic()
            self.archive.snapshot()

    def close(self) -> None:
        for runlog in (self.metrics, self.events, self.rounds):
            runlog.close()
