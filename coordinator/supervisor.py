"""Local worker processes: start, watch, restart after a crash (up to ``max_restarts``), stop.

Workers are fresh interpreters (``python -m pdo.<role>.worker``), never forks of a process that
holds a Zenoh session. A worker that exits 0 has finished; any other exit (a crash, SIGKILL)
is restarted, and restarts from its own checkpoint.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pdo.records.run_dir import RunDir

log = logging.getLogger(__name__)
MODULES = {"archive": "pdo.archive_service.worker", "learner": "pdo.learner.worker",
           "diversifier": "pdo.diversifier.worker"}


@dataclass
class Worker:
    role: str
    index: int
    command: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    restarts: int = 0
    finished: bool = False
    started_at: float = 0.0
    exits: list[int] = field(default_factory=list)

    @property
    def pid(self) -> int:
        return self.process.pid if self.process else 0

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None


class Supervisor:
    def __init__(self, config_path: Path, run_dir: Path, connect: list[str], max_restarts: int = 3) -> None:
        self.config_path, self.run_dir, self.connect = config_path, run_dir, connect
        self.max_restarts = max_restarts
        self.workers: dict[tuple[str, int], Worker] = {}
        RunDir(run_dir).logs.mkdir(parents=True, exist_ok=True)

    def start(self, role: str, index: int = 0) -> Worker:
        command = [sys.executable, "-m", MODULES[role], "--config", str(self.config_path), "--run-dir",
                   str(self.run_dir)]
        if role == "learner":
            command += ["--index", str(index)]
        for endpoint in self.connect:
            command += ["--connect", endpoint]
        worker = Worker(role, index, command, RunDir(self.run_dir).worker_log(role, index)
)
        self.workers[(role, index)] = worker
        self._spawn(worker)
        return worker

    def _spawn(self, worker: Worker) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
        with open(worker.log_path, "a") as log_file:
            worker.process = subprocess.Popen(worker.command, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                              start_new_session=True)
        worker.started_at = time.time()

    def check(self) -> list[Worker]:
        """Restart crashed workers; returns those restarted now."""
        restarted = []
        for worker in self.workers.values():
            if worker.finished or worker.process is None or worker.process.poll() is None:
                continue
            code = worker.process.returncode
            worker.exits.append(code)
            if code == 0:
                worker.finished = True
                continue
            if worker.restarts >= self.max_restarts:
                log.error("%s %d died (exit %s) and has no restarts left", worker.role, worker.index, code)
                worker.finished = True
                continue
            worker.restarts += 1
            log.warning("%s %d died (exit %s); restart %d", worker.role, worker.index, code, worker.restarts)
            self._spawn(worker)
            restarted.append(worker)
        return restarted

    def stop(self, role: str, timeout: float = 30.0) -> None:
        """SIGTERM the role's workers (they finish their step and save), SIGKILL after ``timeout``."""
        chosen = [w for (r, _), w in self.workers.items() if r == role and w.running]
        for worker in chosen:
            worker.process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for worker in chosen:
            try:
                worker.process.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                worker.process.kill()
                worker.process.wait()
            worker.finished = True

    def stop_all(self) -> None:
        for role in ("learner", "diversifier", "archive"):
            self.stop(role)
