"""An experiment folder read back for the report: each run's state, summary, config and
best-so-far curve (``RunInfo``), and the ``Context`` the report's sections share."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdo.experiments.spec import Plan, PlannedRun, run_dir, run_state
from pdo.records.run_dir import RunDir
from pdo.records.runlog import read_rows

from .paper_results import canonical_method
from .stats import REPS
from .tables import RunResult, best_so_far, number

# ---------------------------------------------------------------------- reading the folder


@dataclass
class RunInfo:
    run: PlannedRun
    directory: Path
    state: str  # done, partial, pending (pdo.experiments.spec.run_state)
    summary: object = None  # pdo.records.summary.Summary
    config: object = None  # the run's RunConfig (its config.yaml, else the plan's)
    curve: tuple[np.ndarray, np.ndarray] = field(default_factory=lambda: (np.asarray([]), np.asarray([])))

    @property
    def finished(self) -> bool:
        return self.state == "done"

    def result(self) -> RunResult:
        stats = dict(self.summary.stats.model_dump()) if self.summary is not None and self.summary.stats else {}
        if len(self.curve[1]):
            stats["final_best"] = float(self.curve[1][-1])
        return RunResult(self.run.name, self.run.task, self.run.method, self.run.seed, self.run.value,
                         self.finished, stats)


def submissions(directory: Path) -> list[tuple[float, float]]:
    """(env steps, fitness) of every evaluation of every learner of a run."""
    points = []
    for learner in RunDir(directory).learner_dirs():
        points += [(number(r.get("env_steps")), number(r.get("fitness"))) for r in read_rows(learner.submissions)]
    return points


def read_run(experiment_dir: Path, run: PlannedRun) -> RunInfo:
    from pdo.config.loader import ConfigError, load_config
    from pdo.records.summary import Summary

    directory = run_dir(experiment_dir, run)
    info = RunInfo(run, directory, run_state(directory))
    paths = RunDir(directory)
    if paths.summary.exists():
        with contextlib.suppress(ValueError, OSError):  # an unreadable summary: an unfinished run
            info.summary = Summary.load(directory)
    try:
        info.config = load_config(paths.config) if paths.is_run() else run.resolve()
    except (ConfigError, OSError):
        info.config = None
    info.curve = best_so_far(submissions(directory))
    return info


def read_experiment(experiment_dir: Path) -> tuple[Plan, list[RunInfo]]:
    the_plan = Plan.read(experiment_dir)
    return the_plan, [read_run(experiment_dir, run) for run in the_plan.runs]


# ---------------------------------------------------------------------- the report's parts


@dataclass
class Context:
    plan: Plan
    infos: list[RunInfo]
    out: Path  # the experiment folder
    figures: Path
    notes: list[str] = field(default_factory=list)
    reps: int = REPS  # bootstrap resamples of rliable's CIs (pdo report --reps)

    @property
    def entries(self) -> list[str]:
        return [m.name for m in self.plan.spec.methods]

    @property
    def values(self) -> dict[str, float | None]:
        return {m.name: m.value for m in self.plan.spec.methods}

    @property
    def results(self) -> list[RunResult]:
        return [i.result() for i in self.infos]

    def canonical(self) -> dict[str, str | None]:
        """Entry -> the paper's method: by its name, else by its runs' config method."""
        out = {}
        for entry in self.entries:
            methods = {i.config.method for i in self.infos if i.run.method == entry and i.config is not None}
            out[entry] = canonical_method(entry) or (canonical_method(methods.pop()) if len(methods) == 1 else None)
        return out

    def label(self, entry: str) -> str:
        value = self.values.get(entry)
        return entry if value is None or self.plan.spec.report != "ablation" else f"{entry} ({value:g})"

    def task_infos(self, task: str) -> list[RunInfo]:
        return [i for i in self.infos if i.run.task == task]

    def env_id(self, task: str) -> str | None:
        ids = {i.config.env.id for i in self.task_infos(task) if i.config is not None}
        return ids.pop() if len(ids) == 1 else None

    def rel(self, path: Path) -> str:
        return path.relative_to(self.out).as_posix()


def image_link(ctx: Context, path: Path, alt: str) -> str:
    return f"![{alt}]({ctx.rel(path)})"
