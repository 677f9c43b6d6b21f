"""What a finished run reports: the ``Summary`` that ``pdo.run`` returns and writes to ``summary.json``."""

from __future__ import annotations

import hashlib
import json
import logging
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

from pdo.records.files import atomic_write_bytes
from pdo.records.run_dir import RunDir
from pdo.wire.protocol import ArchiveStatsReply

if TYPE_CHECKING:
    from pdo.config import RunConfig

log = logging.getLogger(__name__)
#: distributions whose versions a summary records (what decides the numbers a run produces)
VERSIONED = ("pdo", "torch", "numpy", "gymnasium", "mujoco", "jsbsim", "eclipse-zenoh", "msgpack", "pydantic")
# fields that name where a run lives, not what it computes: two runs that differ only here share a hash
_PLACE_FIELDS = ("run_id",)
_PLACE_SECTIONS = {"logging": ("output_dir", "progress"), "zenoh": ("listen", "connect", "config_file")}


def config_hash(config: RunConfig) -> str:
    """sha256 of the resolved config, without its id, output folder and network endpoints."""
    data = config.model_dump(mode="json")
    for name in _PLACE_FIELDS:
        data.pop(name, None)
    for section, names in _PLACE_SECTIONS.items():
        for name in names:
            data.get(section, {}).pop(name, None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


class Summary(BaseModel):
    """The end of one run, in either mode; ``stats`` is the archive's last statistics."""

    model_config = ConfigDict(extra="forbid")

    run_id: str
    method: str
    mode: Literal["processes", "serial"]
    run_dir: str = Field(description="The run directory, relative to where the run was started (as `figures`).")
    stats: ArchiveStatsReply | None = None
    rounds: int = Field(0, ge=0, description="Evaluation rounds reached (round 1: the untrained agents).")
    exploitations: int = Field(0, ge=0, description="Exploitations the learners carried out.")
    diversity_phases_due: int = Field(0, ge=0, description="Rounds that called for a diversity phase.")
    diversity_phases: int = Field(0, ge=0, description="Diversity phases that ran.")
    learner_env_steps: list[int] = Field(default_factory=list, description="Env steps of each learner at the end.")
    env_steps: int = Field(0, ge=0, description="Training env steps of all learners together.")
    complete: bool = Field(False, description="Every learner reached its budget: the run was not stopped early.")
    wall_s: float = Field(0.0, ge=0, description="Seconds the run ran; a resumed run adds its earlier sessions.")
    cpu_s: float = Field(0.0, ge=0, description="CPU seconds of the run's process and the local workers it started "
                         "(workers on other hosts not counted; a resumed run: its last session only); 0: not "
                         "recorded (older runs).")
    config_hash: str = Field("", description="sha256 of the resolved config without its id, folder and endpoints.")
    versions: dict[str, str] = Field(default_factory=dict, description="Python and the packages that shape results.")
    source_revision: str = Field("", description="git commit of the source that ran (-dirty: with uncommitted "
                                 "changes); empty outside a git checkout.")
    figures: list[str] = Field(default_factory=list)

    @classmethod
    def of_run(cls, config: RunConfig, learner_env_steps: list[int], **fields) -> Summary:
        """A summary with the derived fields (totals, completeness, hash, versions) filled in; the
        runners pass ``source_revision`` (``pdo.records.provenance``: it asks git, which a pure module must not)."""
        budget = config.budget.env_steps_per_learner
        complete = bool(learner_env_steps) and min(learner_env_steps) >= budget
        return cls(run_id=config.run_id, method=config.method, learner_env_steps=learner_env_steps,
                   env_steps=sum(learner_env_steps), complete=complete, config_hash=config_hash(config),
                   versions=package_versions(), **fields)

    def save(self, run_dir: Path) -> Path:
        path = RunDir(run_dir).summary
        # atomic: an experiment runner takes a present summary.json as a finished run
        atomic_write_bytes(path, (json.dumps(self.model_dump(mode="json"), indent=2) + "\n").encode())
        return path

    def save_retrying(self, run_dir: Path, attempts: int = 5, wait_s: float = 3.0) -> Path | None:
        """:meth:`save`, tried ``attempts`` times ``wait_s`` apart while it raises OSError (a full disk
        may come back); one line logged for each failure, None when it never was written. Never raises OSError."""
        for attempt in range(1, attempts + 1):
            try:
                return self.save(run_dir)
            except OSError as exc:
                last = attempt == attempts
                log.log(logging.ERROR if last else logging.WARNING, "%s not written (try %d of %d): %s%s",
                        RunDir(run_dir).summary, attempt, attempts, exc,
                        "; the run's summary is only in this output" if last else f"; again in {wait_s:g} s")
                if not last:
                    time.sleep(wait_s)
        return None

    @classmethod
    def load(cls, run_dir: Path) -> Summary:
        return cls.model_validate_json(RunDir(run_dir).summary.read_text())
