"""Serial mode: every role of a run in this process, one round at a time, over the in-process bus.

The same classes as the service's workers (``LearnerWorker``, ``DiversifierWorker``,
``ArchiveService``, ``RoundKeeper``), wired by the same :func:`pdo.wiring.connect`, on a
:class:`pdo.bus.LocalBus`. No port, no subprocess, no thread: a run can be stepped through in
a debugger or a notebook, and the same config and seed give the same archive (ids, fitness,
weights). What it gives up is the service's point, the two phases running side by side.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.archive_service.service import ArchiveService
from pdo.bus import LocalBus
from pdo.config import RunConfig
from pdo.config_loader import save_config
from pdo.diversifier.worker import DiversifierWorker
from pdo.files import shown_path
from pdo.keys import RunKeys
from pdo.learner.worker import LearnerWorker
from pdo.methods import method_row
from pdo.process import apply_message_caps
from pdo.protocol import ActorInfo, JoinReply, RunStatus
from pdo.provenance import source_revision
from pdo.run_dir import RunDir
from pdo.run_lock import RunLock
from pdo.runlog import RunLog
from pdo.summary import Summary
from pdo.wiring import connect

from .live_archive import LiveArchive
from .round_keeper import EVENTS, RoundKeeper, write_event
from .run import finish_figures, metrics_row, open_metrics, phase_diagnostics, summary_table


def algorithm_1(learners: list[LearnerWorker], archive: ArchiveService, diversifier: DiversifierWorker | None,
                keeper: RoundKeeper, stop: threading.Event, after_round=lambda: None) -> None:
    """The paper's Algorithm 1 with the public code's rhythm, one round per pass.

    Round 1 evaluates the untrained agents. Then each pass: the round keeper counts the round the
    learners' evaluations complete, orders the worst learner's exploitation and calls for a
    diversity phase, which runs at once on this round's archive and states; then every learner
    obeys its commands (the exploitation) and trains to its next evaluation, which it submits
    to the archive, where it is inserted only on merit.
    """
    for learner in learners:
        learner.begin()
    while not stop.is_set():
        archive.poll()
        keeper.update(announce_every=None)
        if diversifier is not None:
            diversifier.step()
        after_round()
        if all(learner.done for learner in learners):
            break
        for learner in learners:
            learner.train_to_next_evaluation()
    for learner in learners:
        learner.end(flush_timeout=0.0)
    archive.poll()


def run_serial(config: RunConfig, run_dir: Path, stop: threading.Event | None = None,
               console: Console | None = None) -> Summary:
    """Run ``config`` in this process to its budget; the summary is also written to ``summary.json``."""
    stop, console = stop or threading.Event(), console or Console()
    apply_message_caps(config)  # the in-process bus encodes and decodes as the wire does
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = RunLock(RunDir(run_dir).coordinator_lock, "coordinator")  # one runner per run directory
    save_config(config, RunDir(run_dir).config)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.learner.torch_threads)  # as in the workers; also keeps the run reproducible
    bus, started = LocalBus(), time.time()
    events = RunLog(RunDir(run_dir).events, EVENTS)

    def event(*args) -> None:
        write_event(events, *args)

    archive = ArchiveService(config, run_dir, bus)
    learners = [LearnerWorker(config, i, run_dir, bus, deterministic_ids=True) for i in range(config.population)]
    diversifier = (DiversifierWorker(config, run_dir, bus, stop, deterministic_ids=True)
                   if method_row(config.method).diversity_phase else None)
    def status(_request, _key) -> RunStatus:
        actors = [ActorInfo(role="learner", index=w.index, host=socket.gethostname(), pid=os.getpid(),
                            env_steps=w.learner.env_steps, fitness=w.fitness) for w in learners]
        return RunStatus(run_id=config.run_id, started_at=started, elapsed_s=time.time() - started, actors=actors,
                         archive_image=live.info)

    def join(_request, _key) -> JoinReply:
        return JoinReply(accepted=False, reason="a serial run takes no workers")

    keys = RunKeys(config.run_id)
    ports = connect(bus, "coordinator", keys, handlers={"status": status, "join": join})
    keeper = RoundKeeper(config, ports, run_dir, event)
    metrics = open_metrics(config, run_dir)
    live = LiveArchive(run_dir, metrics)  # the archive's picture each round
    budget = config.population * config.budget.env_steps_per_learner
    try:
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[archive]}"), TimeRemainingColumn(), console=console,
                      disable=not config.logging.progress) as progress:
            task = progress.add_task(f"{config.run_id} (serial)", total=budget, archive="")

            def after_round() -> None:
                phases = diversifier.phase if diversifier else 0
                step = min(keeper.learner_steps().values(), default=0)  # the archive's TensorBoard step
                if keeper.refresh_stats() is not None:
                    diagnostics = phase_diagnostics(diversifier.last_status if diversifier else None)
                    metrics.write(metrics_row(started, keeper, phases, diagnostics), step=step)
                live.update(keeper.schedule.number, step, lambda: ports.ask_json("archive_elites"))
                stats = keeper.stats
                best = "-" if stats is None or stats.max_fitness is None else f"{stats.max_fitness:.1f}"
                progress.update(task, completed=sum(w.learner.env_steps for w in learners),
                                archive=f"round {keeper.schedule.number}, best {best}")

            algorithm_1(learners, archive, diversifier, keeper, stop, after_round)
            after_round()
        keeper.report_unfinished()
        listing = ports.ask_json("archive_elites")
        live.final(listing, keeper.schedule.number, min(keeper.learner_steps().values(), default=0))
        summary = Summary.of_run(
            config, [w.learner.env_steps for w in learners], mode="serial", run_dir=shown_path(run_dir),
            stats=keeper.stats,
            rounds=keeper.schedule.number, exploitations=keeper.exploitations,
            diversity_phases_due=keeper.schedule.phases_due, diversity_phases=diversifier.phase if diversifier else 0,
            wall_s=time.time() - started, figures=finish_figures(run_dir, listing),
            source_revision=source_revision())
    finally:
        for learner in learners:
            learner.close()
        if diversifier is not None:
            diversifier.close()
        archive.close()
        ports.close()
        keeper.close()
        for runlog in (metrics, events):
            runlog.close()
        bus.close()
        torch.set_num_threads(threads)
        lock.release()
    summary.save(run_dir)
    if config.logging.progress:
        console.print(summary_table(summary))
    return summary
