"""``pdo-experiment SPEC``: run an experiment's matrix of methods x seeds (x tasks), resumable.

    pdo-experiment configs/experiments/dogfight-table1-small.yaml            # runs/experiments/<name>
    pdo-experiment SPEC --out DIR --jobs 2

Each run is a normal run directory under ``DIR/runs/`` and runs as its own ``pdo run`` process
(its own router on its own port), pinned to a disjoint slice of the cores: as many side by side as
the cores hold whole (``--jobs`` overrides). The live table reads each run's ``metrics.csv``.
Interrupted (Ctrl-C, SIGTERM), the runs stop cleanly; started again with the same spec, finished
runs are skipped and unfinished ones resume from their checkpoints (serial-mode ones start over).
Every spec is validated before anything starts. Afterwards: ``pdo report DIR``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import yaml
from rich.console import Console
from rich.live import Live
from rich.table import Table

from pdo.config.loader import ConfigError
from pdo.records.files import atomic_write_bytes
from pdo.records.run_dir import ExperimentDir, RunDir
from pdo.records.run_lock import RunDirLocked, RunLock
from pdo.records.runlog import read_rows
from pdo.wire.transport import free_tcp_ports

from .spec import (
    Plan,
    PlannedRun,
    can_resume,
    core_sets,
    jobs_for,
    load_spec,
    plan,
    run_dir,
    run_state,
    usable_cores,
)
from .status import Progress

# a stopping run stops its learners, diversifier and archive in turn (up to 30 s each), then writes
# its figures and summary: give it that before killing what is left
STOP_GRACE_S = 150.0


@dataclass
class Slot:
    cores: list[int]
    run: PlannedRun | None = None
    process: subprocess.Popen | None = None
    log: object = None


def _command(run: PlannedRun, directory: Path, mode: str, endpoint: str) -> list[str]:
    base = [sys.executable, "-m", "pdo.cli", "run"]
    if can_resume(directory, mode):
        # --resume takes the run's own config.yaml; only its router endpoint is new (the old port may be taken)
        config_file = RunDir(directory).config
        config = yaml.safe_load(config_file.read_text())
        config.setdefault("zenoh", {})["listen"] = [endpoint]
        config.setdefault("logging", {})["progress"] = False
        atomic_write_bytes(config_file, yaml.safe_dump(config, sort_keys=False).encode())
        return [*base, "--resume", str(directory)]
    if directory.exists():
        # a serial run, or one that never reached its first round: start over, unless it is alive
        RunLock(RunDir(directory).coordinator_lock, "coordinator").release()  # RunDirLocked if its pdo run lives
        shutil.rmtree(directory)
    sets = [*run.overrides, f"zenoh.listen=[{endpoint}]", "logging.progress=false"]
    return [*base, run.config, "--run-dir", str(directory), "--mode", mode, *(f"--set={s}" for s in sets)]


def _tail(directory: Path) -> dict[str, str]:
    """The last row of a run's metrics.csv; a torn or unreadable file reads as no row."""
    try:
        rows = read_rows(RunDir(directory).metrics)
    except (OSError, csv.Error, UnicodeDecodeError):
        return {}
    return {k: v for k, v in rows[-1].items() if isinstance(k, str) and isinstance(v, str)} if rows else {}


def _number(row: dict[str, str], key: str, digits: int = 1) -> str:
    try:
        return f"{float(row[key]):.{digits}f}"
    except (KeyError, ValueError, TypeError):
        return ""


def _kill_workers(directory: Path) -> None:
    """SIGKILL every process whose command line names the run directory: its workers live in
    sessions of their own, out of reach of the coordinator's process group."""
    needle = str(directory).encode()
    for proc in Path("/proc").glob("[0-9]*"):
        with contextlib.suppress(OSError, ValueError):
            if needle in (proc / "cmdline").read_bytes() and int(proc.name) != os.getpid():
                os.kill(int(proc.name), signal.SIGKILL)


class ExperimentRunner:
    def __init__(self, the_plan: Plan, out: Path, jobs: int | None = None, console: Console | None = None) -> None:
        self.plan, self.out, self.paths = the_plan, out, ExperimentDir(out)
        self.console = console or Console()
        self.budgets = {r.name: r.resolve().budget.env_steps_per_learner for r in the_plan.runs}
        populations = [r.resolve().population for r in the_plan.runs]
        per_run = the_plan.spec.cores_per_run or max(populations)
        cores = usable_cores()
        self.progress = Progress.load(self.paths.status, {r.name: run_state(run_dir(out, r)) for r in the_plan.runs})
        todo = sum(state != "done" for state in self.progress.state.values())
        self.slots = [Slot(c) for c in core_sets(cores, jobs or jobs_for(len(cores), per_run, max(1, todo)))]
        # set by a signal handler: a plain flag, since an Event's lock may be held by the interrupted wait
        self.stopping = False

    # ------------------------------------------------------------------ the loop

    def run(self) -> int:
        queue = [r for r in self.plan.runs if self.progress.state[r.name] != "done"]
        skipped = len(self.plan.runs) - len(queue)
        self.console.print(f"experiment {self.plan.spec.name}: {len(self.plan.runs)} runs, {skipped} already "
                           f"finished, {len(self.slots)} side by side on cores "
                           f"{', '.join(str(s.cores) for s in self.slots)}; folder {self.out}")
        try:
            with Live(self._table(), console=self.console, refresh_per_second=1, transient=False) as live:
                while (queue or self._busy()) and not self.stopping:
                    for slot in self.slots:
                        if slot.process is not None and slot.process.poll() is not None:
                            self._finished(slot)
                        if slot.process is None and queue and not self.stopping:
                            self._start(slot, queue.pop(0))
                    live.update(self._table())
                    time.sleep(1.0)
                live.update(self._table())
        finally:  # a signal, or the runner's own failure: no run goes on unsupervised
            self._stop_all()
        failed = [n for n, s in self.progress.state.items() if s != "done"]
        if self.stopping:
            self.console.print(f"stopped: {len(failed)} runs unfinished; the same command resumes them")
            return 130
        if failed:
            self.console.print(f"{len(failed)} runs did not finish: {', '.join(failed)} (logs in {self.paths.logs})")
            return 1
        self.console.print(f"every run finished; next: pdo report {self.out}")
        return 0

    def _busy(self) -> bool:
        return any(slot.process is not None for slot in self.slots)

    def _start(self, slot: Slot, run: PlannedRun) -> None:
        directory = run_dir(self.out, run)
        try:
            command = _command(run, directory, self.plan.spec.mode, f"tcp/127.0.0.1:{free_tcp_ports()[0]}")
        except RunDirLocked as exc:  # its pdo run is alive (another runner's, or one left over): leave it be
            self.console.print(f"{time.strftime('%H:%M:%S')} skip {run.name}: {exc}")
            self.progress.state[run.name] = "failed"
            self.progress.save(self.paths.status)
            return
        self.paths.logs.mkdir(parents=True, exist_ok=True)
        slot.log = self.paths.run_log(run.name).open("ab")
        # its own process group: a Ctrl-C in the terminal reaches the runner, which stops each run in order
        slot.process = subprocess.Popen(command, stdout=slot.log, stderr=subprocess.STDOUT, start_new_session=True)
        if hasattr(os, "sched_setaffinity"):  # before the run spawns its workers, which inherit it
            with contextlib.suppress(OSError):  # it exited already: _finished reports it
                os.sched_setaffinity(slot.process.pid, slot.cores)
        slot.run = run
        resumed = " (resumed from its checkpoints)" if "--resume" in command else ""
        self.console.print(f"{time.strftime('%H:%M:%S')} start {run.name} on cores {slot.cores}{resumed}")
        self.progress.state[run.name] = "running"
        self.progress.attempts[run.name] = self.progress.attempts.get(run.name, 0) + 1
        self.progress.cores[run.name] = list(slot.cores)
        self.progress.save(self.paths.status)

    def _finished(self, slot: Slot) -> None:
        run, code = slot.run, slot.process.returncode
        state = run_state(run_dir(self.out, run))
        if code == 0 and state == "done":
            self.progress.state[run.name] = "done"
        elif self.stopping or code < 0:  # stopped by us or killed by a signal: not a failure of the run
            self.progress.state[run.name] = "interrupted"
        else:
            self.progress.state[run.name] = "failed" if code else state
        self.progress.exits.setdefault(run.name, []).append(code)
        # a line per event, so that a log (no terminal: no live table) shows the experiment's course
        self.console.print(f"{time.strftime('%H:%M:%S')} {self.progress.state[run.name]} {run.name} (exit {code})")
        slot.log.close()
        slot.run = slot.process = slot.log = None
        self.progress.save(self.paths.status)

    def _stop_all(self) -> None:
        for slot in self.slots:
            if slot.process is not None and slot.process.poll() is None:
                slot.process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for slot in self.slots:
            if slot.process is None:
                continue
            try:
                slot.process.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(slot.process.pid, signal.SIGKILL)
                slot.process.wait()
                _kill_workers(run_dir(self.out, slot.run))
            self._finished(slot)

    def _table(self) -> Table:
        table = Table(title=f"{self.plan.spec.name}")
        for column in ("run", "state", "env steps", "rounds", "max fitness", "coverage", "QD-score", "elapsed"):
            table.add_column(column, justify="left" if column in ("run", "state") else "right")
        for run in self.plan.runs:
            row = _tail(run_dir(self.out, run))
            steps = row.get("min_learner_steps", "")
            share = f" ({int(steps) / self.budgets[run.name]:.0%})" if steps.isdigit() else ""
            table.add_row(run.name, self.progress.state[run.name], f"{steps}{share}", row.get("rounds", ""),
                          _number(row, "max_fitness"), _number(row, "coverage", 3), _number(row, "qd_score", 0),
                          _number(row, "elapsed_s", 0))
        return table


def _same_runs(old: Plan, new: Plan) -> bool:
    """The same runs, whichever checkout holds the configs: a plan records each config's absolute path,
    and a frozen worktree rebuilt elsewhere (a new machine) must resume its experiment. So the spec's
    methods (their configs relative to the spec) and each run but its absolute path are compared."""
    def portable(the_plan: Plan) -> tuple:
        return the_plan.spec.methods, tuple(replace(r, config=Path(r.config).name) for r in the_plan.runs)

    return portable(old) == portable(new)


def prepare(spec_path: Path, out: Path | None) -> tuple[Plan, Path]:
    """Validate the spec and every run config; refuse a folder that holds another experiment's plan."""
    the_plan = plan(load_spec(spec_path), spec_path.resolve().parent)
    out = out or Path("runs") / "experiments" / the_plan.spec.name
    existing = ExperimentDir(out).plan
    if existing.exists():
        try:
            old = Plan.from_json(existing.read_text())
        except (ValueError, TypeError, KeyError) as exc:
            raise ConfigError(f"{existing} does not read ({exc}): give another --out, or remove the folder") from None
        if not _same_runs(old, the_plan) or old.spec.mode != the_plan.spec.mode:
            raise ConfigError(f"{out} holds another plan of experiment {old.spec.name!r} (its runs or mode differ): "
                              "give another --out, or remove the folder")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(existing, the_plan.to_json().encode())
    return the_plan, out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = "\n".join(__doc__.splitlines()[2:]).replace("``", "")  # the docstring, as plain text
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("spec", type=Path, help="the experiment file (configs/experiments/*.yaml)")
    parser.add_argument("--out", type=Path, help="the experiment folder (default: runs/experiments/<name>)")
    parser.add_argument("--jobs", type=int, help="runs side by side (default: as the cores allow)")
    parser.add_argument("--dry-run", action="store_true", help="validate and list the runs; start nothing")
    parser.add_argument("--launcher", choices=("local", "slurm"), default="local",
                        help="local: the runs as processes of this host (default); slurm: each run a Slurm job "
                             "through submitit, with the spec's slurm: resources (OUT on a shared filesystem)")


def command(args: argparse.Namespace) -> int:
    """``pdo experiment``: validate, then run (or resume) the matrix; 130 when interrupted."""
    if args.jobs is not None and args.jobs < 1:
        raise SystemExit("pdo experiment: --jobs must be at least 1")
    try:
        if args.dry_run:
            the_plan = plan(load_spec(args.spec), args.spec.resolve().parent)
            for run in the_plan.runs:
                print(f"{run.name}: {run.config} {' '.join(run.overrides)}")
            return 0
        the_plan, out = prepare(args.spec, args.out)
    except ConfigError as exc:
        raise SystemExit(f"pdo experiment: {exc}") from None
    try:  # one runner per experiment folder
        lock = RunLock(ExperimentDir(out).lock, "pdo experiment")
    except RunDirLocked as exc:
        raise SystemExit(f"pdo experiment: {exc}") from None
    if args.launcher == "slurm":
        from .slurm import SlurmRunner, slurm_available

        if (why := slurm_available()) is not None:
            lock.release()
            raise SystemExit(f"pdo experiment: --launcher slurm: {why}")
        runner = SlurmRunner(the_plan, out)
    else:
        runner = ExperimentRunner(the_plan, out, args.jobs)

    def stop(*_) -> None:
        runner.stopping = True

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, stop)
    try:
        return runner.run()
    finally:
        lock.release()


def main(argv: list[str] | None = None) -> int:
    """``pdo-experiment``, an alias: ``pdo experiment`` with ``argv``."""
    from pdo.cli.app import main as pdo

    return pdo(["experiment", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
