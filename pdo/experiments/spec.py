"""An experiment: a matrix of methods x seeds (x tasks), each cell a normal run directory.

    name: dogfight-table1-small
    report: table1                 # what `pdo report` draws: table1, curves or ablation
    tasks: [dogfight]
    seeds: [0, 1, 2]
    set: [budget.env_steps_per_learner=300000]      # every run
    methods:
      - {name: pbt, config: ../dogfight/pbt.yaml}
      - {name: pdo, config: ../dogfight/pdo.yaml, set: [diversity.epochs=5]}

A method's ``config`` is relative to the experiment file and may hold ``{task}``
(``../mujoco/{task}-pdo.yaml``). Run ``<task>-<method>-s<seed>`` gets ``seed`` and ``run_id``
overrides after the experiment's and the method's own. Everything here is pure: the runner
(``pdo.experiments.runner``) starts the processes, ``pdo report`` reads the results.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from pdo.config import RunConfig, StrictModel
from pdo.config.loader import ConfigError, format_validation_error, load_config
from pdo.config.methods import method_row
from pdo.config.user_packages import check_task
from pdo.records.run_dir import ExperimentDir, RunDir
from pdo.records.summary import Summary

_NAME = r"^[A-Za-z0-9_.-]+$"


class MethodEntry(StrictModel):
    name: str = Field(..., pattern=_NAME, description="The method's row in tables and legends, e.g. pdo.")
    config: str = Field(..., min_length=1, description="Run config, relative to the experiment file; {task} "
                        "is replaced by each task's name.")
    set: list[str] = Field(default_factory=list, description="Overrides for this method's runs (KEY=VALUE).")
    value: float | None = Field(None, description="The ablation's x value of this entry (e.g. diversity epochs).")


class SlurmResources(StrictModel):
    """What each run's job asks of a Slurm cluster (``pdo experiment --launcher slurm``)."""

    partition: str | None = Field(None, description="sbatch --partition (default: the cluster's default).")
    cpus_per_run: int | None = Field(None, ge=1, description="sbatch --cpus-per-task of a run's job; default: "
                                     "the spec's cores_per_run, else the run's population + 2 (archive, diversifier).")
    mem_gb: float = Field(8.0, gt=0, description="sbatch --mem of a run's job, in GB.")
    time_min: int = Field(240, ge=1, description="sbatch --time of a run's job, in minutes. A run cut off by it "
                          "stops cleanly (SIGTERM) and resumes from its checkpoints when the experiment is run again.")
    sbatch: dict[str, str] = Field(default_factory=dict, description="Further sbatch options without the dashes, "
                                   "e.g. {account: myproj, qos: normal, constraint: cpu}.")

    def cpus_for(self, cores_per_run: int | None, population: int) -> int:
        return self.cpus_per_run or cores_per_run or population + 2


class ExperimentSpec(StrictModel):
    name: str = Field(..., pattern=_NAME, description="The experiment's name: its folder under --out's parent.")
    description: str = Field("", description="What the experiment reproduces, for the report's header.")
    report: Literal["table1", "curves", "ablation"] = Field(
        "table1", description="What `pdo report` draws: the paper's Table I, the MuJoCo curves, or the ablation.")
    paper: str | None = Field(None, description="Key of the paper's own numbers to print beside ours "
                              "(pdo.reports.paper_results), e.g. dogfight_table1.")
    ablation: str | None = Field(None, description="The ablation's x axis label, e.g. 'diversity epochs'.")
    tasks: list[str] = Field(..., min_length=1, description="Task names, substituted for {task} in configs.")
    seeds: list[int] = Field(..., min_length=1, description="Seeds; every method runs each one.")
    methods: list[MethodEntry] = Field(..., min_length=1)
    set: list[str] = Field(default_factory=list, description="Overrides for every run (KEY=VALUE).")
    mode: Literal["processes", "serial"] = Field("processes", description="How each run runs (pdo run --mode).")
    cores_per_run: int | None = Field(None, ge=1, description="Cores one run needs; default: its population.")
    slurm: SlurmResources = Field(default_factory=SlurmResources, description="Each run's job on a Slurm "
                                  "cluster (pdo experiment --launcher slurm).")

    @field_validator("tasks")
    @classmethod
    def _task_names(cls, tasks: list[str]) -> list[str]:
        for task in tasks:
            if not task or not all(c.isalnum() or c in "_.-" for c in task):
                raise ValueError(f"task name {task!r} must be letters, digits, '_', '.' or '-'")
        if len(set(tasks)) != len(tasks):
            raise ValueError("tasks repeat")
        return tasks

    @field_validator("seeds")
    @classmethod
    def _distinct_seeds(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds) or min(seeds) < 0:
            raise ValueError("seeds must be distinct and >= 0")
        return seeds

    @model_validator(mode="after")
    def _distinct_methods(self) -> ExperimentSpec:
        names = [m.name for m in self.methods]
        if len(set(names)) != len(names):
            raise ValueError(f"method names repeat: {names}")
        if self.report == "ablation" and any(m.value is None for m in self.methods):
            raise ValueError("an ablation gives every method entry its x value")
        return self


@dataclass(frozen=True)
class PlannedRun:
    """One cell of the matrix: which config, with which overrides, in which folder."""

    name: str
    task: str
    method: str
    seed: int
    value: float | None
    config: str  # absolute path of the run config file
    overrides: tuple[str, ...]

    def resolve(self) -> RunConfig:
        return load_config(self.config, list(self.overrides))


@dataclass(frozen=True)
class Plan:
    spec: ExperimentSpec
    runs: tuple[PlannedRun, ...]

    def to_json(self) -> str:
        return json.dumps({"spec": self.spec.model_dump(mode="json"), "runs": [asdict(r) for r in self.runs]},
                          indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Plan:
        data = json.loads(text)
        runs = tuple(PlannedRun(**{**r, "overrides": tuple(r["overrides"])}) for r in data["runs"])
        return cls(ExperimentSpec.model_validate(data["spec"]), runs)

    @classmethod
    def read(cls, experiment_dir: Path) -> Plan:
        path = ExperimentDir(experiment_dir).plan
        if not path.exists():
            raise FileNotFoundError(f"{experiment_dir} is not an experiment folder (no {path.name})")
        return cls.from_json(path.read_text())


def load_spec(path: str | Path) -> ExperimentSpec:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the experiment ({exc})") from None
    try:
        return ExperimentSpec.model_validate(data if isinstance(data, dict) else {})
    except ValidationError as exc:
        raise ConfigError(format_validation_error(str(path), exc)) from None


def plan(spec: ExperimentSpec, spec_dir: Path) -> Plan:
    """Expand the matrix and validate every run's config now, so that a bad cell stops nothing half-way."""
    runs = []
    # seed-major: every method's first seed runs before any second seed, so an experiment cut short
    # still compares every method
    for task in spec.tasks:
        for seed in spec.seeds:
            for method in spec.methods:
                config = (Path(spec_dir) / method.config.replace("{task}", task)).resolve()
                if not config.exists():
                    raise ConfigError(f"method {method.name}, task {task}: no config file {config}")
                name = f"{task}-{method.name}-s{seed}"
                overrides = (*spec.set, *method.set, f"seed={seed}", f"run_id={name}")
                run = PlannedRun(name, task, method.name, seed, method.value, str(config), overrides)
                try:
                    resolved = run.resolve()
                    check_task(resolved.env)  # its env id, packages and descriptor exist here
                except ValueError as exc:  # ConfigError and TaskError
                    raise ConfigError(f"run {name}: {exc}") from None
                if spec.mode == "serial" and not method_row(resolved.method).serial:
                    raise ConfigError(f"run {name}: method {resolved.method} needs mode processes (its learners "
                                      "train in a lockstep)")
                runs.append(run)
    return Plan(spec, tuple(runs))


# ---------------------------------------------------------------------- where each run stands

RunState = Literal["pending", "partial", "done"]


def run_dir(experiment_dir: Path, run: PlannedRun) -> Path:
    return ExperimentDir(experiment_dir).run(run.name).root


def run_state(directory: Path) -> RunState:
    """done: its summary says every learner reached the budget; partial: started, not done."""
    if not RunDir(directory).is_run():
        return "pending"
    if RunDir(directory).summary.exists():
        try:
            if Summary.load(directory).complete:
                return "done"
        except (ValueError, OSError):
            pass  # a summary that does not read is not a finished run
    return "partial"


def can_resume(directory: Path, mode: str) -> bool:
    """A partial processes-mode run continues from its checkpoints; serial runs start again."""
    return mode == "processes" and RunDir(directory).rounds.exists()


def jobs_for(cores: int, cores_per_run: int, runs: int) -> int:
    """Runs side by side: as many as the cores hold whole, at least one, no more than there are runs."""
    return max(1, min(runs, cores // max(1, cores_per_run)))


def core_sets(cores: list[int], jobs: int) -> list[list[int]]:
    """Disjoint, near-equal slices of the usable cores, one per job slot (each run's fair share)."""
    if jobs < 1 or not cores:
        raise ValueError("need at least one job and one core")
    if jobs > len(cores):
        return [list(cores) for _ in range(jobs)]  # more jobs than cores: they share them all
    size, extra = divmod(len(cores), jobs)
    out, start = [], 0
    for slot in range(jobs):
        end = start + size + (1 if slot < extra else 0)
        out.append(list(cores[start:end]))
        start = end
    return out


def usable_cores() -> list[int]:
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else list(range(os.cpu_count() or 1))
