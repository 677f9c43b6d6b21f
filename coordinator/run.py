"""``pdo-coordinator``: host the Zenoh router, run PDO's processes, drive exploitation, log.

    pdo-coordinator                                  # the embedded default (Hopper-v5, M = 2)
    pdo-coordinator configs/smoke/pdo-pendulum.yaml --set budget.env_steps_per_learner=4096
    pdo-coordinator CONFIG --no-local-learners       # learners join from other hosts (pdo-worker)

The run directory (``logging.output_dir / run_id``) receives the resolved config, the archive
snapshots and journal, per-learner checkpoints, worker logs, ``metrics.csv`` (archive stats over
time), ``rounds.csv`` (each round: when, its env steps, whether it exploited and called for a
diversity phase), ``events.csv`` (exploitations as they happened, restarts, joins), TensorBoard
scalars and the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import logging
import signal
import socket
import threading
import time
from collections.abc import Iterable
from pathlib import Path

import zenoh
from rich.console import Console
from rich.live import Live
from rich.table import Table

from pdo import protocol
from pdo.config import BANDIT_METHODS, RunConfig
from pdo.config_loader import config_from_mapping, load_config, save_config
from pdo.keys import RunKeys
from pdo.protocol import (
    ActorInfo,
    ArchiveStatsReply,
    Command,
    DiversifierStatus,
    EliteBatchReply,
    ExploitReport,
    JoinReply,
    JoinRequest,
    LearnerStatus,
    RoundStatus,
    RunStatus,
    SelectRequest,
)
from pdo.transport import Latest, QueryServer, TransportError, open_router, publish, publisher, request, request_json

from .defaults import default_config
from .figures import archive_heatmap, metric_curves
from .rounds import LearnerReport, Round, RoundSchedule
from .supervisor import Supervisor

log = logging.getLogger(__name__)
METRICS = ("elapsed_s", "num_elites", "coverage", "qd_score", "qd_score_raw", "max_fitness", "mean_fitness",
           "min_fitness", "num_submissions", "num_inserted", "min_learner_steps", "rounds", "exploitations",
           "diversity_phases")
ROUNDS = ("round", "time", "env_steps", "archive_size", "started", "exploit_learner", "exploit_elite", "diversify")


class Coordinator:
    def __init__(self, config: RunConfig, run_dir: Path, local_learners: bool = True, max_restarts: int = 3,
                 console: Console | None = None, local_services: bool = True) -> None:
        self.config, self.run_dir, self.local_learners = config, run_dir, local_learners
        self.local_services = local_services
        self.console = console or Console()
        self.keys = RunKeys(config.run_id)
        run_dir.mkdir(parents=True, exist_ok=True)
        self.config_path = save_config(config, run_dir / "config.yaml")
        self.session = open_router(config.zenoh)
        self.statuses = Latest(self.session, self.keys.learner_status_all, LearnerStatus)
        self.diversifier = Latest(self.session, self.keys.diversifier_status, DiversifierStatus)
        self.server = QueryServer(self.session)
        self.server.add(self.keys.coordinator_status, lambda payload, _: self.run_status(), json_replies=True)
        self.server.add(self.keys.coordinator_join, lambda payload, _: self.join(protocol.decode(payload, JoinRequest)))
        self.remote: dict[tuple[str, int], ActorInfo] = {}
        self.alive: set[tuple[str, int]] = set()
        self._seen_alive: set[tuple[str, int]] = set()
        self._joined_at: dict[tuple[str, int], float] = {}
        self._liveliness = self.session.liveliness().declare_subscriber(self.keys.alive_all, self._on_alive,
                                                                       history=True)
        # workers stop on their own when this token has been gone a while (a crashed coordinator)
        self._token = self.session.liveliness().declare_token(self.keys.alive("coordinator"))
        self.stopping = False  # the run is over: joins are refused
        self.population = config.population
        self.commands = {i: publisher(self.session, self.keys.learner_command(i)) for i in range(config.population)}
        self.diversifier_command = publisher(self.session, self.keys.diversifier_command)
        self.archive_command = publisher(self.session, self.keys.archive_command)
        self.round_out = publisher(self.session, self.keys.coordinator_round)
        self.exploit_reports = self.session.declare_subscriber(self.keys.learner_exploits_all,
                                                               zenoh.handlers.FifoChannel(256))
        self.supervisor = Supervisor(self.config_path, run_dir, config.zenoh.listen, max_restarts)
        self.schedule = RoundSchedule(config, config.population)
        self.exploitations = 0  # reported by the learners as done
        self._exploit_rounds: set[int] = set()  # rounds whose exploit command is not reported on yet
        self.started = time.time()
        self.stats: ArchiveStatsReply | None = None
        self._metrics = self._open_csv("metrics.csv", METRICS)
        self._rounds = self._open_csv("rounds.csv", ROUNDS)
        self._events = self._open_csv("events.csv", ("time", "event", "role", "index", "detail"))
        self._tb = None
        if config.logging.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(run_dir / "tb"))

    def _open_csv(self, name: str, fields):
        path = self.run_dir / name
        fresh = not path.exists()
        handle = open(path, "a", newline="")  # noqa: SIM115 (closed in close())
        writer = csv.writer(handle)
        if fresh:
            writer.writerow(fields)
        return handle, writer

    def event(self, event: str, role: str = "", index: int | str = "", detail: str = "") -> None:
        handle, writer = self._events
        writer.writerow([f"{time.time():.3f}", event, role, index, detail])
        handle.flush()

    # ------------------------------------------------------------------ the run

    def run(self, stop: threading.Event) -> dict:
        if self.local_services:
            self.supervisor.start("archive")
        self._wait_for_archive(stop, timeout=60.0 if self.local_services else 600.0)
        if self.local_learners:
            for index in range(self.config.population):
                self.supervisor.start("learner", index)
        if self.config.method == "pdo" and self.local_services:
            self.supervisor.start("diversifier")
        last_stats = last_round_status = 0.0
        with Live(self._table(), console=self.console, refresh_per_second=2,
                  transient=not self.config.logging.progress) as live:
            while not stop.is_set() and not self._learners_done():
                self.server.poll()
                for worker in self.supervisor.check():
                    self.event("restart", worker.role, worker.index, f"exit {worker.exits[-1]}")
                if self._next_round() or time.monotonic() - last_round_status >= 1.0:
                    publish(self.round_out, self.round_status())  # repeated: a late subscriber learns it too
                    last_round_status = time.monotonic()
                self._read_exploit_reports()
                if time.monotonic() - last_stats >= 2.0:
                    self._record_stats()
                    last_stats = time.monotonic()
                    if self.config.logging.progress:
                        live.update(self._table())
                if self.config.budget.wall_time_s and time.time() - self.started > self.config.budget.wall_time_s:
                    break
                self.server.poll(timeout=0.05)
            if self.config.logging.progress:
                live.update(self._table())  # the last frame shows where the learners ended
        return self._finish()

    def _on_alive(self, sample) -> None:
        """Liveliness: a token appears when an actor starts and vanishes within moments of its death.

        Runs on a Zenoh thread; the main thread only reads ``self.alive`` through copies."""
        try:
            role, index = RunKeys.parse_alive(str(sample.key_expr))
        except ValueError:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self.alive.add((role, index))
            self._seen_alive.add((role, index))
        else:
            self.alive.discard((role, index))

    def join(self, request_: JoinRequest) -> JoinReply:
        """A worker from another host asks for a role index and the run's config."""
        if self.stopping:
            return JoinReply(accepted=False, reason="the run is over")
        if request_.role != "learner":
            taken = (request_.role, 0) in self.alive
            index = 0
        else:
            # busy: alive, running here, or handed out moments ago to a worker still starting up
            reserved = {key for key, when in self._joined_at.items()
                        if key not in self._seen_alive and time.time() - when < 120.0}
            busy = self.alive | reserved | {key for key, w in self.supervisor.workers.items() if w.running}
            free = [i for i in range(self.population) if ("learner", i) not in busy]
            index = request_.requested_index if request_.requested_index is not None else (
                free[0] if free else self.population)
            taken = ("learner", index) in busy
        if taken:
            return JoinReply(accepted=False, reason=f"{request_.role} {index} is already running")
        if request_.role == "learner" and index >= self.population:
            self._grow(index + 1)
        self._joined_at[(request_.role, index)] = time.time()
        self._seen_alive.discard((request_.role, index))
        self.remote[(request_.role, index)] = ActorInfo(role=request_.role, index=index, host=request_.host,
                                                        pid=request_.pid)
        self.event("join", request_.role, index, f"{request_.host} pid {request_.pid}")
        return JoinReply(accepted=True, index=index, config_yaml=self.config_path.read_text())

    def _grow(self, population: int) -> None:
        """A learner joined beyond M: the run grows (exploitation covers it from now on)."""
        for index in range(self.population, population):
            self.commands[index] = publisher(self.session, self.keys.learner_command(index))
        self.population = population
        self.schedule.grow(population)

    def _wait_for_archive(self, stop: threading.Event, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not stop.is_set():
            self.server.poll()  # remote workers join meanwhile
            try:
                self.stats = request(self.session, self.keys.archive_stats, None, ArchiveStatsReply, timeout=2.0)
                return
            except TransportError:
                self.supervisor.check()
                if time.monotonic() > deadline:
                    raise RuntimeError("the archive service did not come up; see logs/archive-0.log") from None
                time.sleep(0.2)

    def _learners_done(self) -> bool:
        """Every learner index has finished: a local process that exited 0, or a status at budget."""
        budget = self.config.budget.env_steps_per_learner
        steps = self._learner_steps()
        for index in range(self.population):
            worker = self.supervisor.workers.get(("learner", index))
            if worker is not None and worker.finished:
                continue
            if steps.get(index, 0) < budget:
                return False
        return True

    def _learner_steps(self) -> dict[int, int]:
        return {s.learner: s.env_steps for s in self.statuses.snapshot().values()}

    def _next_round(self) -> Round | None:
        """Count a round when every learner has reported a new evaluation; exploit when it says so."""
        reports = {s.learner: LearnerReport(s.evaluations, s.env_steps, s.fitness, s.finished)
                   for s in self.statuses.snapshot().values()}
        if not self.schedule.reached(reports):
            return None
        found = self.schedule.observe(reports, self._archive_size())  # the start needs a fresh count
        if found is None:
            return None
        elite = self._exploit(found) if found.exploit is not None else None
        handle, writer = self._rounds
        writer.writerow([found.number, f"{time.time():.3f}", found.env_steps, found.archive_size, int(found.started),
                         "" if found.exploit is None else found.exploit, elite or "", int(found.diversify)])
        handle.flush()
        return found

    def _archive_size(self) -> int:
        try:
            self.stats = request(self.session, self.keys.archive_stats, None, ArchiveStatsReply, timeout=2.0)
        except TransportError:
            return 0
        return self.stats.num_elites

    def _exploit(self, found: Round) -> str | None:
        """Choose the replacing elite from ids alone; the learner fetches its state itself."""
        if self.config.exploitation.selection == "clustered":  # one of the bests of M clusters (EDO-CS)
            select = SelectRequest(mode="clustered", k=1, clusters=self.population, parts="info")
        else:
            select = SelectRequest(mode="sample", k=1, parts="info")
        try:
            batch = request(self.session, self.keys.archive_select, select, EliteBatchReply, timeout=30.0)
        except TransportError as exc:
            self.event("exploit_failed", "learner", found.exploit, f"round {found.number}: {exc}")
            return None
        if not batch.elites:
            self.event("exploit_failed", "learner", found.exploit, f"round {found.number}: the archive is empty")
            return None
        elite = batch.elites[0].info
        publish(self.commands[found.exploit], Command(action="exploit", elite_id=elite.id, round=found.number,
                                                      reason="worst latest evaluation of the round"))
        self._exploit_rounds.add(found.number)
        return elite.id

    def _read_exploit_reports(self) -> None:
        """events.csv records each exploitation as the learner carried it out (or why it could not)."""
        while (sample := self.exploit_reports.try_recv()) is not None:
            try:
                report = protocol.decode(sample.payload.to_bytes(), ExploitReport)
            except protocol.ProtocolError as exc:
                log.warning("ignored a bad exploit report: %s", exc)
                continue
            where = f"round {report.round}" if report.round is not None else "joining"
            self._exploit_rounds.discard(report.round)
            if report.loaded is None:
                self.event("exploit_failed", "learner", report.learner, f"{where}: {report.requested}: {report.detail}")
                continue
            self.exploitations += 1
            note = "" if report.loaded == report.requested else f" (instead of {report.requested}: {report.detail})"
            fitness = "" if report.fitness is None else f" fitness {report.fitness:.2f}"
            self.event("exploit", "learner", report.learner, f"{where}: {report.loaded}{fitness}{note}")

    def round_status(self) -> RoundStatus:
        rounds = self.schedule.rounds
        due = [r.number for r in rounds if r.diversify]
        return RoundStatus(round=len(rounds), env_steps=rounds[-1].env_steps if rounds else 0,
                           started=bool(rounds) and rounds[-1].started, phases_due=len(due),
                           last_phase_round=due[-1] if due else None, exploitations=self.schedule.exploitations)

    def _record_stats(self) -> None:
        try:
            self.stats = request(self.session, self.keys.archive_stats, None, ArchiveStatsReply, timeout=2.0)
        except TransportError:
            return
        steps = self._learner_steps()
        phases = self.diversifier.snapshot()
        row = {"elapsed_s": time.time() - self.started, "min_learner_steps": min(steps.values(), default=0),
               "rounds": self.schedule.number, "exploitations": self.exploitations,
               "diversity_phases": max((p.phase + 1 for p in phases.values()), default=0),
               **self.stats.model_dump()}
        handle, writer = self._metrics
        writer.writerow(["" if row.get(k) is None else row[k] for k in METRICS])
        handle.flush()
        if self._tb is not None:
            for key in ("num_elites", "coverage", "qd_score", "qd_score_raw", "max_fitness", "mean_fitness",
                        "min_fitness"):
                if row.get(key) is not None:
                    self._tb.add_scalar(f"archive/{key}", row[key], int(row["elapsed_s"]))

    # ------------------------------------------------------------------ views

    def run_status(self) -> RunStatus:
        statuses = {s.learner: s for s in self.statuses.snapshot().values()}
        actors = []
        for (role, index), worker in sorted(self.supervisor.workers.items()):
            status = statuses.get(index) if role == "learner" else None
            actors.append(ActorInfo(role=role, index=index, host=socket.gethostname(), pid=worker.pid,
                                    alive=worker.running, env_steps=status.env_steps if status else 0,
                                    fitness=status.fitness if status else None, restarts=worker.restarts))
        local = {(a.role, a.index) for a in actors}
        for key, info in sorted(self.remote.items()):
            if key in local:
                continue
            status = statuses.get(key[1]) if key[0] == "learner" else None
            actors.append(info.model_copy(update={
                "alive": key in self.alive, "env_steps": status.env_steps if status else 0,
                "fitness": status.fitness if status else None}))
        return RunStatus(run_id=self.config.run_id, started_at=self.started, elapsed_s=time.time() - self.started,
                         actors=actors)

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
        if self.stats is not None:
            phases = max((p.phase + 1 for p in self.diversifier.snapshot().values()), default=0)
            best = "-" if self.stats.max_fitness is None else f"{self.stats.max_fitness:.1f}"
            raw = "" if self.stats.qd_score_raw is None else f" (raw {self.stats.qd_score_raw:.1f})"
            table.caption = (f"archive: {self.stats.num_elites} elites, coverage {self.stats.coverage:.2f}, "
                             f"QD-score {self.stats.qd_score:.1f}{raw}, best {best}; round {self.schedule.number}, "
                             f"exploitations {self.exploitations}, diversity phases {phases}")
        return table

    # ------------------------------------------------------------------ the end

    def _finish(self) -> dict:
        self.stopping = True
        self._send_stop([("learner", i) for i in self.commands] + [("diversifier", 0)])
        self.supervisor.stop("learner")
        self.supervisor.stop("diversifier")
        self._stop_remote(("learner", "diversifier"), timeout=60.0)  # their last submissions still need the archive
        self._record_stats()
        listing = None
        with contextlib.suppress(TransportError):
            listing = request_json(self.session, self.keys.archive_elites, timeout=10.0)
        self._stop_remote(("archive",), timeout=30.0)
        self.supervisor.stop("archive")
        figures = [metric_curves(self.run_dir / "metrics.csv", self.run_dir / "metrics.png")]
        if listing is not None:
            heatmap = archive_heatmap(listing, self.run_dir / "archive.png")
            figures += [heatmap] if heatmap else []
        self._read_exploit_reports()
        for number in sorted(self._exploit_rounds):  # commands that came after the learner's last iteration
            found = self.schedule.rounds[number - 1]
            self.event("exploit_not_done", "learner", found.exploit, f"round {number}: the learner finished first")
        summary = {"stats": self.stats.model_dump() if self.stats else None, "figures": [str(f) for f in figures],
                   "rounds": self.schedule.number, "exploitations": self.exploitations,
                   "diversity_phases_due": self.schedule.phases_due, "run_dir": str(self.run_dir)}
        self._print_summary(summary)
        return summary

    def _send_stop(self, actors: Iterable[tuple[str, int]]) -> None:
        for role, index in sorted(actors):
            channel = {"diversifier": self.diversifier_command, "archive": self.archive_command}.get(
                role, self.commands.get(index))
            if channel is not None:
                publish(channel, Command(action="stop", reason="run over"))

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
                self.server.poll(timeout=0.2)

    def _print_summary(self, summary: dict) -> None:
        table = Table(title=f"PDO run {self.config.run_id} finished in {time.time() - self.started:.0f} s")
        table.add_column("metric")
        table.add_column("value", justify="right")
        stats = summary["stats"] or {}
        for key in ("num_elites", "coverage", "qd_score", "qd_score_raw", "max_fitness", "num_submissions",
                    "num_inserted"):
            value = stats.get(key)
            table.add_row(key, "-" if value is None else f"{value:.3f}" if isinstance(value, float) else str(value))
        for key in ("rounds", "exploitations", "diversity_phases_due"):
            table.add_row(key, str(summary[key]))
        table.add_row("run directory", summary["run_dir"])
        for figure in summary["figures"]:
            table.add_row("figure", figure)
        self.console.print(table)

    def close(self) -> None:
        self.supervisor.stop_all()
        self.statuses.close()
        self.diversifier.close()
        self._liveliness.undeclare()
        self._token.undeclare()
        self.server.close()
        self.exploit_reports.undeclare()
        for pub in [*self.commands.values(), self.diversifier_command, self.archive_command, self.round_out]:
            pub.undeclare()
        for handle, _ in (self._metrics, self._rounds, self._events):
            handle.close()
        if self._tb is not None:
            self._tb.close()
        self.session.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="pdo-coordinator", description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", help="run config (default: the embedded Hopper-v5 PDO run)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    parser.add_argument("--run-dir", type=Path, help="default: logging.output_dir / run_id")
    parser.add_argument("--no-local-learners", action="store_true", help="learners join with pdo-worker")
    parser.add_argument("--no-local-workers", action="store_true",
                        help="every role (archive, learners, diversifier) joins with pdo-worker from other hosts")
    parser.add_argument("--max-restarts", type=int, default=3)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s coordinator %(levelname)s %(message)s")
    if args.config:
        config = load_config(args.config, args.set)
    else:
        from pdo.config_loader import apply_overrides

        config = config_from_mapping(apply_overrides(default_config().model_dump(mode="json"), args.set),
                                     source="embedded default")
    if config.method in BANDIT_METHODS:
        raise SystemExit(f"method {config.method} cannot run yet: its bandit-weighted DvD objective is not built "
                         "(the config validates); runnable methods: ppo, ppg (pdo-train), pbt, pdo")
    run_dir = args.run_dir or Path(config.logging.output_dir) / config.run_id
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    coordinator = Coordinator(config, run_dir, local_learners=not (args.no_local_learners or args.no_local_workers),
                              max_restarts=args.max_restarts, local_services=not args.no_local_workers)
    try:
        coordinator.run(stop)
    finally:
        coordinator.close()


if __name__ == "__main__":
    main()
