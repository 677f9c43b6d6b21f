"""The coordinator of ``pdo run`` (processes mode): host the Zenoh router, run PDO's processes, log.

    pdo run                                          # the embedded default (Hopper-v5, M = 2); alias pdo-coordinator
    pdo run configs/smoke/pdo-pendulum.yaml --set budget.env_steps_per_learner=4096
    pdo run CONFIG --no-local-learners               # learners join from other hosts (pdo worker)

The run directory (``logging.output_dir / run_id``) receives the resolved config, the archive
snapshots and journal, per-learner checkpoints, worker logs, ``metrics.csv`` (archive stats over
time), ``rounds.csv`` (each round: when, its env steps, whether it exploited and called for a
diversity phase), ``events.csv`` (exploitations as they happened, restarts, joins), TensorBoard
scalars and the figures.
"""

from __future__ import annotations

import contextlib
import logging
import shutil
import socket
import threading
import time
from collections.abc import Iterable
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.table import Table

from pdo.config import RunConfig
from pdo.config.loader import save_config
from pdo.config.methods import method_row
from pdo.records.cpu_clock import process_tree_cpu_s
from pdo.records.files import DISK_WAIT_S, shown_path
from pdo.records.provenance import source_revision
from pdo.records.run_dir import RunDir
from pdo.records.run_lock import RunLock
from pdo.records.runlog import RunLog
from pdo.records.summary import Summary
from pdo.wire import access
from pdo.wire.bus import TransportError
from pdo.wire.identity import by_learner
from pdo.wire.keys import RunKeys
from pdo.wire.process import apply_message_caps
from pdo.wire.protocol import (
    ActorInfo,
    Command,
    JoinReply,
    JoinRequest,
    LearnerStatus,
    RunStatus,
)
from pdo.wire.transport import ZenohBus, open_router
from pdo.wire.wiring import connect, hold_liveliness, watch_liveliness

from .joins import JoinBook
from .live_archive import LiveArchive
from .round_keeper import EVENTS, RoundKeeper, write_event
from .run_records import finish_figures, metrics_row, open_metrics, phase_diagnostics, previous_elapsed, summary_table
from .supervisor import Supervisor

log = logging.getLogger(__name__)
def check_free_space(run_dir: Path, min_free_mb: float, console: Console) -> bool:
    """Warn at the start when the run directory's disk is nearly full; True if it is."""
    free_mb = shutil.disk_usage(run_dir).free / 2**20
    if free_mb >= min_free_mb:
        return False
    message = (f"only {free_mb:.0f} MiB free for {run_dir} (logging.min_free_disk_mb: {min_free_mb:.0f}); with a "
               "full disk the archive refuses submissions, which the learners keep on disk and retry")
    log.warning(message)
    console.print(f"[yellow]warning:[/] {message}")
    return True


def _progress(status: LearnerStatus | None) -> dict:
    """An actor's row from its learner's latest status (nothing for other roles)."""
    if status is None:
        return {}
    return {"env_steps": status.env_steps, "fitness": status.fitness, "lockstep_steps": status.lockstep_steps,
            "lockstep_missed": status.lockstep_missed, "lockstep_wait_s": status.lockstep_wait_s,
            "disk_error": status.disk_error}


class Coordinator:
    """The service's coordinator: the Zenoh router, the local worker processes, rounds, logs."""

    def __init__(self, config: RunConfig, run_dir: Path, local_learners: bool = True, max_restarts: int = 3,
                 console: Console | None = None, local_services: bool = True, resume: bool = False,
                 shared_run_dir: bool = False) -> None:
        self.config, self.run_dir, self.local_learners = config, run_dir, local_learners
        self.shared_run_dir = shared_run_dir  # remote workers read their credentials from run_dir
        self.local_services = local_services
        self.console = console or Console()
        self.keys = RunKeys(config.run_id)
        run_dir.mkdir(parents=True, exist_ok=True)
        self.lock = RunLock(RunDir(run_dir).coordinator_lock, "coordinator")  # before anything is written
        try:
            self._open(config, run_dir, max_restarts, resume)
        except BaseException:
            self.lock.release()
            raise

    def _open(self, config: RunConfig, run_dir: Path, max_restarts: int, resume: bool) -> None:
        apply_message_caps(config)
        self.low_disk = check_free_space(run_dir, config.logging.min_free_disk_mb, self.console)
        self.config_path = save_config(config, RunDir(run_dir).config)
        # per-run identities and the ACL the router enforces (pdo.wire.access); workers started here log in
        # from run_dir/access/, which they cannot do from other hosts
        remote_workers = not (self.local_learners and self.local_services)
        self.bus = ZenohBus(open_router(config.zenoh, access.prepare(config, run_dir, remote_workers,
                                                                     self.shared_run_dir)))
        self.ports = connect(self.bus, "coordinator", self.keys, handlers={
            "status": lambda _request, _key: self.run_status(), "join": lambda request, _key: self.join(request)})
        self.remote: dict[tuple[str, int], ActorInfo] = {}
        self.alive: set[tuple[str, int]] = set()
        zconfig = config.zenoh
        self.joins = JoinBook(zconfig.join_hold_s, zconfig.joins_per_host, zconfig.joins_pending_max)
        self._liveliness = watch_liveliness(self.bus, "coordinator", self.keys, self._on_alive)
        # workers stop on their own when this token has been gone a while (a crashed coordinator)
        self._token = hold_liveliness(self.bus, "coordinator", self.keys)
        self.stopping = False  # the run is over: joins are refused
        self._disk_errors: dict[int, str] = {}  # learners that report a full disk, as last logged
        self.supervisor = Supervisor(self.config_path, run_dir, config.zenoh.listen, max_restarts)
        self.events = RunLog(RunDir(run_dir).events, EVENTS)
        self.keeper = RoundKeeper(config, self.ports, run_dir, self.event)
        self.started = time.time()
        if resume:
            rounds = self.keeper.resume()
            self.event("resume", "coordinator", 0, f"after round {rounds}")
            # elapsed time goes on from the last row the killed session wrote, so curves stay monotone
            # and the summary's wall time counts each session once
            self.started -= previous_elapsed(RunDir(run_dir).metrics)
        self.metrics = open_metrics(config, run_dir)
        self.live = LiveArchive(run_dir, self.metrics)  # the archive's picture each round
        # the DvD methods' minibatch lockstep, in this process (docs/methods/dvd.md); imported here
        # because its joint gradient needs torch, which the other methods' coordinator does not load
        self.hub = None
        if method_row(config.method).lockstep:
            from .lockstep_hub import HubThread

            self.hub = HubThread(config, self.bus, run_dir).start()

    @property
    def population(self) -> int:
        return self.keeper.population

    def event(self, event: str, role: str = "", index: int | str | None = "", detail: str = "") -> None:
        write_event(self.events, event, role, index, detail)

    # ------------------------------------------------------------------ the run

    def run(self, stop: threading.Event) -> Summary:
        if self.local_services:
            self.supervisor.start("archive")
        self._wait_for_archive(stop, timeout=60.0 if self.local_services else 600.0)
        if self.local_learners:
            for index in range(self.config.population):
                self.supervisor.start("learner", index)
        if method_row(self.config.method).diversity_phase and self.local_services:
            self.supervisor.start("diversifier")
        last_stats = 0.0
        server = self.ports.server
        with Live(self._table(), console=self.console, refresh_per_second=2,
                  transient=not self.config.logging.progress) as live:
            while not stop.is_set() and not self._learners_done():
                server.poll()
                for worker in self.supervisor.check():
                    self.event("restart", worker.role, worker.index, f"exit {worker.exits[-1]}")
                self.keeper.update()
                self.live.update(self.keeper.schedule.number, self._step(),
                                 lambda: self.ports.ask_json("archive_elites", timeout=5.0))
                if self.hub is not None:
                    self.hub.hub.weight = self.keeper.weight
                if time.monotonic() - last_stats >= 2.0:
                    self._record_stats()
                    last_stats = time.monotonic()
                    if self.config.logging.progress:
                        live.update(self._table())
                if self.config.budget.wall_time_s and time.time() - self.started > self.config.budget.wall_time_s:
                    break
                server.poll(timeout=0.05)
            if self.config.logging.progress:
                live.update(self._table())  # the last frame shows where the learners ended
        return self._finish()

    def _on_alive(self, key: str, alive: bool) -> None:
        """Liveliness: a token appears when an actor starts and vanishes within moments of its death.

        Runs on a transport thread; the main thread only reads ``self.alive`` through copies."""
        try:
            role, index = RunKeys.parse_alive(key)
        except ValueError:
            return
        if alive:
            self.alive.add((role, index))
            self.joins.confirm((role, index))
        else:
            self.alive.discard((role, index))

    def join(self, request_: JoinRequest) -> JoinReply:
        """A worker from another host asks for a role index and the run's config."""
        if self.stopping:
            return JoinReply(accepted=False, reason="the run is over")
        now = time.monotonic()
        wait = self.joins.refusal(request_.host, now)
        if wait is not None:  # a flood of joins holds a few indices for seconds (coordinator/joins.py)
            return JoinReply(accepted=False, reason=f"{wait[0]}; ask again in {wait[1]:.0f} s", retry_after_s=wait[1])
        if request_.role != "learner":
            taken = (request_.role, 0) in self.alive
            index = 0
        else:
            # busy: alive, running here, handed out moments ago to a worker still starting up, or done (its
            # budget reached: a second worker on that index would train it again, and leave a lower index
            # the run waits for without a learner)
            budget = self.config.budget.env_steps_per_learner
            done = {("learner", i) for i, steps in self.keeper.learner_steps().items() if steps >= budget}
            busy = self.alive | self.joins.reserved(now) | done | {
                key for key, w in self.supervisor.workers.items() if w.running}
            free = [i for i in range(self.population) if ("learner", i) not in busy]
            following = max([self.population] + [i + 1 for role, i in busy if role == "learner"])
            index = request_.requested_index if request_.requested_index is not None else (
                free[0] if free else following)
            # no gaps (rounds wait for every index below the largest) and no more than max_population
            if index > following or index >= self.config.max_population:
                return JoinReply(accepted=False, reason=f"learner index {index} is out of range: the next one is "
                                 f"{following}, and the run accepts at most {self.config.max_population}")
            taken = ("learner", index) in busy
        if taken:
            return JoinReply(accepted=False, reason=f"{request_.role} {index} is already running")
        self.joins.reserve((request_.role, index), request_.host, now)
        self.remote[(request_.role, index)] = ActorInfo(role=request_.role, index=index, host=request_.host,
                                                        pid=request_.pid)
        self.event("join", request_.role, index, f"{request_.host} pid {request_.pid}")
        return JoinReply(accepted=True, index=index, config_yaml=self.config_path.read_text())

    def _wait_for_archive(self, stop: threading.Event, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not stop.is_set():
            self.ports.server.poll()  # remote workers join meanwhile
            if self.keeper.refresh_stats() is not None:
                return
            self.supervisor.check()
            if time.monotonic() > deadline:
                raise RuntimeError("the archive service did not come up; see logs/archive-0.log")
            time.sleep(0.2)

    def _learners_done(self) -> bool:
        """Every learner of the configured M has finished (a local process that exited 0, or a status
        at budget); a joiner beyond M holds the end only while it is alive and has reported."""
        budget = self.config.budget.env_steps_per_learner
        steps = self.keeper.learner_steps()
        for index in range(self.population):
            worker = self.supervisor.workers.get(("learner", index))
            if worker is not None and worker.finished:
                continue
            joiner = index >= self.config.population
            if joiner and (index not in steps or ("learner", index) not in self.alive):
                continue  # it never reported, or it is gone: the run does not wait for it
            if steps.get(index, 0) < budget:
                return False
        return True

    def _phases(self) -> int:
        return max((p.phase + 1 for p in self.ports.diversifier.snapshot().values()), default=0)

    def _diagnostics(self) -> dict[str, float]:
        if self.hub is not None:
            return self.hub.take_diagnostics()
        phases = list(self.ports.diversifier.snapshot().values())
        return phase_diagnostics(max(phases, key=lambda p: p.phase) if phases else None)

    def _step(self) -> int:
        """TensorBoard's step for the archive's scalars and picture: the slowest learner's env steps."""
        return min(self.keeper.learner_steps().values(), default=0)

    def _record_stats(self) -> None:
        self._log_disk_errors()
        if self.keeper.refresh_stats() is None:
            return
        step = self._step()
        keeper = self.keeper
        bandit = {"lambda": "" if keeper.lambdas is None else keeper.weight, "bandit_reward": keeper.bandit_reward}
        self.metrics.write(metrics_row(self.started, keeper.learner_steps(), keeper.schedule.number,
                                       keeper.exploitations, self._phases(), keeper.stats, bandit,
                                       self._diagnostics()), step=step)
        if self.keeper.lambdas is not None:  # the DvD methods' bandit choice
            reward = self.keeper.bandit_reward
            self.metrics.scalars({"bandit/lambda": self.keeper.weight,
                                  **({} if reward is None else {"bandit/reward": float(reward)})}, step)

    def _log_disk_errors(self) -> None:
        """A full disk is a pause: the learners hold their submissions and retry, the run goes on; one
        warning when a learner starts (or stops) reporting that it cannot write."""
        for index, status in sorted(self.keeper.statuses().items()):
            error, logged = status.disk_error, self._disk_errors.get(index)
            if error and not logged:
                log.warning("learner %d: %s; it trains on and holds its submissions until they are stored",
                            index, error)
                self._disk_errors[index] = error
            elif logged and not error:
                log.warning("learner %d writes again", index)
                del self._disk_errors[index]

    # ------------------------------------------------------------------ views

    def run_status(self) -> RunStatus:
        statuses = self.keeper.statuses()  # by the index of their keys, never their bodies'
        ages = by_learner(self.ports.statuses.ages())
        actors = []
        for (role, index), worker in sorted(self.supervisor.workers.items()):
            status = statuses.get(index) if role == "learner" else None
            actors.append(self._heard(ActorInfo(role=role, index=index, host=socket.gethostname(), pid=worker.pid,
                                                alive=worker.running, restarts=worker.restarts,
                                                **_progress(status)), ages))
        local = {(a.role, a.index) for a in actors}
        for key, info in sorted(self.remote.items()):
            if key in local:
                continue
            status = statuses.get(key[1]) if key[0] == "learner" else None
            actors.append(self._heard(info.model_copy(update={"alive": key in self.alive, **_progress(status)}),
                                      ages))
        return RunStatus(run_id=self.config.run_id, method=self.config.method, started_at=self.started,
                         elapsed_s=time.time() - self.started, actors=actors, bandit=self.keeper.bandit_info(),
                         lockstep=self.hub.info() if self.hub is not None else None,
                         misattributed=self.misattributed(), archive_image=self.live.info)

    def misattributed(self) -> int:
        """Per-learner messages dropped anywhere in the run because their body named another learner
        than their key: here, at the lockstep hub, the diversifier (its latest status) and the archive."""
        phases = self.ports.diversifier.snapshot().values()
        return (self.ports.statuses.misattributed + self.ports.exploits.misattributed
                + (self.hub.misattributed() if self.hub is not None else 0)
                + max((p.misattributed for p in phases), default=0)
                + (self.keeper.stats.num_misattributed if self.keeper.stats is not None else 0))

    def _heard(self, actor: ActorInfo, ages: dict[int, float]) -> ActorInfo:
        """A learner's last-heard age, and a stall flag when it is alive but silent too long."""
        if actor.role != "learner" or actor.index not in ages:
            return actor
        age = ages[actor.index]
        stalled = actor.alive and age > self.config.zenoh.stall_after_s
        if stalled:
            log.warning("learner %d is alive but has not reported for %.0f s", actor.index, age)
        return actor.model_copy(update={"last_heard_s": age, "stalled": stalled})

    def _table(self) -> Table:
        table = Table(title=f"PDO run {self.config.run_id}: {self.config.method}, M = {self.config.population}, "
                      f"{self.config.env.id}")
        for column in ("actor", "env steps", "fitness", "restarts"):
            table.add_column(column, justify="right")
        budget = self.config.budget.env_steps_per_learner
        for actor in self.run_status().actors:
            steps = f"{actor.env_steps}/{budget}" if actor.role == "learner" else ""
            fitness = "" if actor.fitness is None else f"{actor.fitness:.1f}"
            table.add_row(f"{actor.role} {actor.index}", steps, fitness, str(actor.restarts))
        stats = self.keeper.stats
        if stats is not None:
            best = "-" if stats.max_fitness is None else f"{stats.max_fitness:.1f}"
            raw = "" if stats.qd_score_raw is None else f" (raw {stats.qd_score_raw:.1f})"
            if stats.qd_score_min is not None:  # the footnote's other reading: the archive's own minimum as offset
                raw += f", over the archive's min {stats.qd_score_min:.1f}"
            table.caption = (f"archive: {stats.num_elites} elites, coverage {stats.coverage:.2f}, "
                             f"QD-score {stats.qd_score:.1f}{raw}, best {best}; round {self.keeper.schedule.number}, "
                             f"exploitations {self.keeper.exploitations}, diversity phases {self._phases()}")
        return table

    # ------------------------------------------------------------------ the end

    def _finish(self) -> Summary:
        self.stopping = True
        if self._learners_done():  # at the budget, not stopped: a full disk is waited for
            self._wait_for_disk()
        self._send_stop([("learner", i) for i in range(self.population)] + [("diversifier", 0)])
        self.supervisor.stop("learner")
        self.supervisor.stop("diversifier")
        self._stop_remote(("learner", "diversifier"), timeout=60.0)  # their last submissions still need the archive
        self._record_stats()
        listing = None
        with contextlib.suppress(TransportError):
            listing = self.ports.ask_json("archive_elites", timeout=10.0)
        self._stop_remote(("archive",), timeout=30.0)
        self.supervisor.stop("archive")
        self.live.final(listing, self.keeper.schedule.number, self._step())
        figures = finish_figures(self.run_dir, listing)
        self.keeper.report_unfinished()
        steps = self.keeper.learner_steps()
        summary = Summary.of_run(
            self.config, [steps.get(i, 0) for i in range(self.population)], mode="processes",
            run_dir=shown_path(self.run_dir), stats=self.keeper.stats, rounds=self.keeper.schedule.number,
            exploitations=self.keeper.exploitations, diversity_phases_due=self.keeper.schedule.phases_due,
            diversity_phases=self._phases(), wall_s=time.time() - self.started, cpu_s=process_tree_cpu_s(),
            figures=figures,
            source_revision=source_revision())
        summary.save_retrying(self.run_dir)  # a full disk: logged and retried, never a traceback
        self.console.print(summary_table(summary))
        return summary

    def _wait_for_disk(self, timeout: float = DISK_WAIT_S) -> None:
        """Before the learners are stopped, wait while a live one reports that it cannot write: it holds
        evaluated agents in memory, which the disk or the archive may still take. Warned once; given up
        after ``timeout``."""
        deadline, warned = time.monotonic() + timeout, False
        while True:
            stuck = {i: s.disk_error for i, s in sorted(self.keeper.statuses().items())
                     if s.disk_error and ("learner", i) in self.alive}
            if not stuck:
                return
            if time.monotonic() > deadline:
                log.error("the disk is still full after %.0f s; the run ends, and learners %s lose what they hold "
                          "in memory", timeout, sorted(stuck))
                return
            if not warned:
                log.warning("the learners are at their budget; the run waits up to %.0f s for the disk (%s)", timeout,
                            "; ".join(f"learner {i}: {error}" for i, error in stuck.items()))
                warned = True
            self.ports.server.poll(timeout=0.5)

    def _send_stop(self, actors: Iterable[tuple[str, int]]) -> None:
        for role, index in sorted(actors):
            channel = {"diversifier": self.ports.diversifier_command, "archive": self.ports.archive_command}.get(
                role) or self.ports.learner_commands[index]
            channel.put(Command(action="stop", reason="run over"))

    def _stop_remote(self, roles: tuple[str, ...], timeout: float) -> None:
        """Repeat the stop command to every remote actor of ``roles`` until its token is gone.

        A command is pub/sub: one sent before a worker's subscriber exists (a worker still
        starting up) is lost, so it is sent again every second until the worker has left."""
        deadline = time.monotonic() + timeout
        while True:
            remote = {key for key in set(self.alive) if key[0] in roles and not (
                key in self.supervisor.workers and not self.supervisor.workers[key].running)}
            if not remote:
                return
            if time.monotonic() > deadline:
                log.warning("still running after the stop command: %s", sorted(remote))
                return
            self._send_stop(remote)
            for _ in range(5):
                self.ports.server.poll(timeout=0.2)

    def close(self) -> None:
        self.supervisor.stop_all()
        self._liveliness.close()
        self._token.close()
        if self.hub is not None:
            self.hub.close()
        self.ports.close()
        for runlog in (self.metrics, self.events):
            runlog.close()
        self.keeper.close()
        self.bus.close()
        self.lock.release()
