"""``pdo experiment SPEC --launcher slurm``: each run of the matrix as a Slurm job, through submitit.

    pdo experiment configs/experiments/dogfight-table1.yaml --launcher slurm --out /shared/exp/t1

The experiment folder must be on a filesystem the compute nodes share (submitit writes each job's
script, logs and its pickled call under ``OUT/slurm/``). Each job runs the same ``pdo run`` as the
local runner, with its router on a port free on its node, asking for the spec's ``slurm:``
resources (``pdo.experiments.spec.SlurmResources``). The resume rule is the local runner's: finished runs
are skipped; a run that was cut off (its time limit, a node lost) resumes from its checkpoints when
the command is given again. Jobs still queued or running when the command starts again are watched,
not submitted twice. Ctrl-C stops the watching only: the jobs go on (``scancel`` stops them).

Job states come from ``squeue``, and once a job has left the queue from ``scontrol`` or ``sacct``
where the cluster keeps them; whatever they say, a run is done only when its own summary says so.
The pickles are the user's own files on the cluster's filesystem, written and read by submitit
under the user's account; nothing here unpickles a job's result (docs/security.md).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.live import Live

from pdo.records.files import atomic_write_bytes
from pdo.records.run_dir import ExperimentDir
from pdo.wire.transport import free_tcp_ports

from .runner import ExperimentRunner, _command
from .spec import Plan, PlannedRun, run_dir, run_state

#: squeue states of a job that is not over (the rest: it left the queue, or is about to)
LIVE_STATES = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED", "REQUEUE_HOLD",
               "RESIZING", "SIGNALING", "STAGE_OUT", "PREEMPTED"}
#: Slurm's warning before the time limit (sbatch --signal): pdo run needs up to STOP_GRACE_S to stop cleanly
SIGNAL_DELAY_S = 180


def run_in_job(run: PlannedRun, directory: str, mode: str) -> int:
    """On the compute node: the run (or its resumption), its router on a port free there. Slurm's
    SIGTERM, and the SIGUSR2 it sends ``SIGNAL_DELAY_S`` before the time limit, reach ``pdo run``
    as a SIGTERM: it stops cleanly and keeps its checkpoints for the next submission."""
    command = _command(run, Path(directory), mode, f"tcp/127.0.0.1:{free_tcp_ports()[0]}")
    process = subprocess.Popen(command)
    for signum in (signal.SIGTERM, signal.SIGUSR2, signal.SIGINT):
        signal.signal(signum, lambda *_: process.send_signal(signal.SIGTERM))
    code = process.wait()
    if code != 0:  # the job's state says FAILED, and its log why
        raise RuntimeError(f"pdo run {run.name} exited with status {code}")
    return code


def queue_states(user: str | None = None) -> dict[str, str]:
    """job id -> state of the user's jobs in the queue (``squeue``); {} when squeue fails."""
    done = subprocess.run(["squeue", "-h", "-u", user or _user(), "-o", "%i %T"], capture_output=True, text=True)
    if done.returncode != 0:
        return {}
    return dict(line.split(maxsplit=1) for line in done.stdout.splitlines() if " " in line)


def final_state(job_id: str) -> str:
    """A job's state after it left the queue: scontrol while slurmctld remembers it, else sacct, else UNKNOWN."""
    shown = subprocess.run(["scontrol", "show", "job", "-o", job_id], capture_output=True, text=True)
    for field in shown.stdout.split():
        if field.startswith("JobState="):
            return field.removeprefix("JobState=")
    accounted = subprocess.run(["sacct", "-n", "-X", "-P", "-o", "State", "-j", job_id], capture_output=True,
                               text=True)
    lines = accounted.stdout.split()
    return lines[0] if accounted.returncode == 0 and lines else "UNKNOWN"


def _user() -> str:
    import getpass

    return getpass.getuser()


class SlurmRunner(ExperimentRunner):
    """The experiment's runs as Slurm jobs; the live table and status.json as the local runner's."""

    def __init__(self, the_plan: Plan, out: Path, console: Console | None = None, poll_s: float = 5.0) -> None:
        super().__init__(the_plan, out, jobs=1, console=console)
        self.poll_s = poll_s
        self.jobs: dict[str, str] = {}
        with contextlib.suppress(OSError, ValueError):
            self.jobs = {str(k): str(v) for k, v in json.loads(ExperimentDir(out).slurm_jobs.read_text()).items()}

    def _executor(self):
        import submitit  # only this launcher needs it

        spec = self.plan.spec
        executor = submitit.SlurmExecutor(folder=self.paths.slurm / "%j", python=sys.executable)
        executor.update_parameters(mem=f"{int(spec.slurm.mem_gb * 1024)}M", time=spec.slurm.time_min,
                                   signal_delay_s=SIGNAL_DELAY_S, stderr_to_stdout=True,
                                   additional_parameters=dict(spec.slurm.sbatch),
                                   **({"partition": spec.slurm.partition} if spec.slurm.partition else {}))
        return executor

    def _submit(self, executor, run: PlannedRun) -> None:
        spec = self.plan.spec
        cpus = spec.slurm.cpus_for(spec.cores_per_run, run.resolve().population)
        executor.update_parameters(job_name=run.name, cpus_per_task=cpus)
        job = executor.submit(run_in_job, run, str(run_dir(self.out, run)), spec.mode)
        self.jobs[run.name] = str(job.job_id)
        atomic_write_bytes(self.paths.slurm_jobs, (json.dumps(self.jobs, indent=2) + "\n").encode())
        self.progress.state[run.name] = "queued"
        self.progress.attempts[run.name] = self.progress.attempts.get(run.name, 0) + 1
        self.console.print(f"{time.strftime('%H:%M:%S')} submitted {run.name}: job {job.job_id}, {cpus} cpus")

    def run(self) -> int:
        todo = [r for r in self.plan.runs if self.progress.state[r.name] != "done"]
        queued = queue_states()
        watched = {}
        executor = None
        for run in todo:
            job = self.jobs.get(run.name)
            if job in queued:  # a submission of an earlier session still queued or running
                self.console.print(f"{time.strftime('%H:%M:%S')} watching {run.name}: job {job} ({queued[job]})")
            else:
                executor = executor or self._executor()
                self._submit(executor, run)
            watched[run.name] = self.jobs[run.name]
        self.progress.save(self.paths.status)
        self.console.print(f"experiment {self.plan.spec.name}: {len(self.plan.runs)} runs, "
                           f"{len(self.plan.runs) - len(todo)} already finished, {len(watched)} on the cluster; "
                           f"folder {self.out}")
        with Live(self._table(), console=self.console, refresh_per_second=1, transient=False) as live:
            while watched and not self.stopping:
                queued = queue_states()
                for name, job in list(watched.items()):
                    if queued.get(job) in LIVE_STATES:
                        self.progress.state[name] = "running" if queued[job] == "RUNNING" else "queued"
                    else:
                        self._left_queue(name, job)
                        del watched[name]
                self.progress.save(self.paths.status)
                live.update(self._table())
                self._sleep(self.poll_s)
            live.update(self._table())
        if self.stopping:
            self.console.print(f"stopped watching; {len(watched)} jobs go on: scancel {' '.join(watched.values())} "
                               "stops them, the same command watches them again")
            return 130
        failed = [n for n, s in self.progress.state.items() if s != "done"]
        if failed:
            self.console.print(f"{len(failed)} runs did not finish: {', '.join(failed)} (logs in "
                               f"{self.paths.slurm}/JOB_ID/); the same command resubmits them")
            return 1
        self.console.print(f"every run finished; next: pdo report {self.out}")
        return 0

    def _sleep(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while not self.stopping and time.monotonic() < deadline:
            time.sleep(0.2)

    def _left_queue(self, name: str, job: str) -> None:
        slurm = final_state(job)
        done = run_state(run_dir(self.out, next(r for r in self.plan.runs if r.name == name))) == "done"
        self.progress.state[name] = "done" if done else "failed"
        self.progress.exits.setdefault(name, []).append(0 if done else 1)
        self.console.print(f"{time.strftime('%H:%M:%S')} {self.progress.state[name]} {name} (job {job}: {slurm})")


def slurm_available() -> str | None:
    """Why no Slurm cluster can take jobs from here (None: sbatch and squeue are on the PATH)."""
    import shutil

    missing = [tool for tool in ("sbatch", "squeue", "scontrol") if shutil.which(tool) is None]
    if missing:
        return f"no Slurm client here ({', '.join(missing)} not on the PATH; SLURM_CONF={os.environ.get('SLURM_CONF')})"
    return None
