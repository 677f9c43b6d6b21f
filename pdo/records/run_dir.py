"""The layout on disk: every file name of a run directory, a `pdo train` folder and an experiment
folder is written here once. Roles, reports and commands ask for a path by its meaning
(``RunDir(path).metrics``), so a name cannot drift between the writer and its readers, and a run
directory written by an older build still reads (the names below are the ones it used).

Inside ``archive/`` the file names are the archive book's own format (archive_service/book.py);
inside ``access/`` they are here, because `pdo router` and `pdo worker` read them too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

CONFIG = "config.yaml"  # the resolved config: what makes a folder a run directory (or a train folder)
SUMMARY = "summary.json"


@dataclass(frozen=True)
class LearnerDir:
    """``learners/<index>/``: one learner's progress, submissions, checkpoint and unsent agents."""

    root: Path

    @property
    def pending(self) -> Path:  # evaluated agents not yet acknowledged by the archive
        return self.root / "pending"

    @property
    def refused(self) -> Path:  # agents the archive refused, kept for a look
        return self.root / "refused"

    @property
    def lock(self) -> Path:
        return self.root / ".lock"

    @property
    def checkpoint(self) -> Path:
        return self.root / "last.safetensors"

    @property
    def progress(self) -> Path:
        return self.root / "progress.csv"

    @property
    def submissions(self) -> Path:
        return self.root / "submissions.csv"

    @property
    def exploits(self) -> Path:
        return self.root / "exploits.csv"

    @property
    def tb(self) -> Path:
        return self.root / "tb"


@dataclass(frozen=True)
class DiversifierDir:
    """``diversifier/``: one row per diversity phase, and its TensorBoard scalars."""

    root: Path

    @property
    def phases(self) -> Path:
        return self.root / "phases.csv"

    @property
    def tb(self) -> Path:
        return self.root / "tb"


@dataclass(frozen=True)
class RunDir:
    """A `pdo run` directory (either mode): the coordinator's records, the archive, each role's folder."""

    root: Path

    def __init__(self, root: str | os.PathLike[str]) -> None:
        object.__setattr__(self, "root", Path(root))

    def is_run(self) -> bool:
        return self.config.exists()

    @property
    def config(self) -> Path:
        return self.root / CONFIG

    @property
    def summary(self) -> Path:
        return self.root / SUMMARY

    @property
    def coordinator_lock(self) -> Path:  # held by the run's pdo run, either mode
        return self.root / ".coordinator.lock"

    @property
    def metrics(self) -> Path:  # one row per round: the archive's scalars
        return self.root / "metrics.csv"

    @property
    def rounds(self) -> Path:  # the round keeper's decisions (processes mode)
        return self.root / "rounds.csv"

    @property
    def events(self) -> Path:
        return self.root / "events.csv"

    @property
    def lockstep(self) -> Path:  # the bandit methods' joint steps
        return self.root / "lockstep.csv"

    @property
    def tb(self) -> Path:
        return self.root / "tb"

    @property
    def metrics_png(self) -> Path:
        return self.root / "metrics.png"

    @property
    def archive_png(self) -> Path:
        return self.root / "archive.png"

    @property
    def archive_live_png(self) -> Path:  # redrawn every round; RunStatus.archive_image names it
        return self.root / ARCHIVE_LIVE_PNG

    @property
    def archive(self) -> Path:  # the archive book's folder (snapshot and journal)
        return self.root / "archive"

    @property
    def archive_lock(self) -> Path:
        return self.archive / ".lock"

    @property
    def logs(self) -> Path:  # one log per local worker
        return self.root / "logs"

    def worker_log(self, role: str, index: int) -> Path:
        return self.logs / f"{role}-{index}.log"

    @property
    def access(self) -> Path:  # 0700: the run's credentials, the router's dictionary and ACL
        return self.root / "access"

    @property
    def credentials(self) -> Path:  # run id and every identity's password (0600)
        return self.access / "credentials.json"

    @property
    def dictionary(self) -> Path:  # the router's usrpwd dictionary_file (0600)
        return self.access / "usrpwd.txt"

    @property
    def acl(self) -> Path:  # what the router enforces, for reading
        return self.access / "acl.json"

    @property
    def learners(self) -> Path:
        return self.root / "learners"

    def learner(self, index: int) -> LearnerDir:
        return LearnerDir(self.learners / str(index))

    def learner_dirs(self) -> list[LearnerDir]:
        """Every learner folder on disk, in index order."""
        if not self.learners.is_dir():
            return []
        found = [p for p in self.learners.iterdir() if p.is_dir() and p.name.isdigit()]
        return [LearnerDir(p) for p in sorted(found, key=lambda p: int(p.name))]

    @property
    def diversifier(self) -> DiversifierDir:
        return DiversifierDir(self.root / "diversifier")


ARCHIVE_LIVE_PNG = "archive-live.png"  # relative to the run directory, as RunStatus reports it


@dataclass(frozen=True)
class TrainDir:
    """A `pdo train` folder: one learner without a service."""

    root: Path

    def __init__(self, root: str | os.PathLike[str]) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def config(self) -> Path:
        return self.root / CONFIG

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.csv"

    @property
    def tb(self) -> Path:
        return self.root / "tb"

    @property
    def learning_curve(self) -> Path:
        return self.root / "learning_curve.png"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def last(self) -> Path:
        return self.checkpoints / "last.safetensors"

    @property
    def best(self) -> Path:
        return self.checkpoints / "best.safetensors"


@dataclass(frozen=True)
class ExperimentDir:
    """A `pdo experiment` folder: the plan, each run's directory and log, the report."""

    root: Path

    def __init__(self, root: str | os.PathLike[str]) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def plan(self) -> Path:  # the expanded matrix, written when an experiment starts; `pdo report` reads it
        return self.root / "plan.json"

    @property
    def status(self) -> Path:  # each run's state, for the live table and `pdo report`
        return self.root / "status.json"

    @property
    def lock(self) -> Path:
        return self.root / ".experiment.lock"

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    def run(self, name: str) -> RunDir:
        return RunDir(self.runs / name)

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    def run_log(self, name: str) -> Path:
        return self.logs / f"{name}.log"

    @property
    def report(self) -> Path:
        return self.root / "report.md"

    @property
    def figures(self) -> Path:
        return self.root / "figures"

    @property
    def trajectories(self) -> Path:  # the report's Tacview files
        return self.root / "trajectories"

    @property
    def reproduce(self) -> Path:
        return self.root / "reproduce.yaml"

    @property
    def slurm(self) -> Path:  # submitit's folders, one per job
        return self.root / "slurm"

    @property
    def slurm_jobs(self) -> Path:  # run name -> the id of the job last submitted for it
        return self.slurm / "jobs.json"
