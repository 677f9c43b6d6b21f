"""Serial mode: Algorithm 1 in one process, one round at a time, calling the roles' cores directly.

The same cores as the service's workers: :class:`LocalLearner` (what ``learner/worker.py`` wraps),
:class:`DiversityLearner` (``diversifier/worker.py``), :class:`ArchiveBook` (the archive service),
and the same pure round rules (:class:`RoundSchedule`, :func:`exploit_plan`). No bus, no port, no
subprocess, no thread: a run can be stepped through in a debugger or a notebook, and the same
config and seed give the same archive (ids, fitness, weights). What it gives up is the service's
point, the two phases running side by side.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.agent.schema import AgentSchema
from pdo.archive_service.book import ArchiveBook
from pdo.config import RunConfig
from pdo.config.loader import save_config
from pdo.config.methods import method_row
from pdo.diversifier.local import DiversityLearner
from pdo.learner.local import LocalLearner
from pdo.records.cpu_clock import process_tree_cpu_s
from pdo.records.files import shown_path
from pdo.records.provenance import source_revision
from pdo.records.run_dir import RunDir
from pdo.records.run_lock import RunLock
from pdo.records.summary import Summary
from pdo.wire.protocol import ErrorReply, SelectRequest

from .round_keeper import round_row
from .rounds import LearnerReport, Round, RoundSchedule, exploit_plan
from .run_records import finish_figures, summary_table
from .serial_records import SerialRecords

log = logging.getLogger(__name__)


def algorithm_1(population: list[LocalLearner], archive: ArchiveBook, diversity: DiversityLearner | None,
                schedule: RoundSchedule, records: SerialRecords, stop: threading.Event) -> None:
    """The paper's Algorithm 1 with the public code's rhythm: a round is every learner's next evaluation.

    Round 1 is the untrained population's evaluation. At each round the pure rules decide whether
    the worst learner exploits the archive and whether a diversity phase runs; then each learner
    optimises reward to its next evaluation and is offered to the archive, which keeps an agent
    only on merit."""
    # Initialize population Θ and archive A = ∅; add_to_archive(θ_j, A) for j = 1..M
    for learner in population:
        if not learner.restarted:
            add_to_archive(archive, learner, records)
    owed: tuple[Round, int] | None = None  # a due phase waits for B to hold a batch of states
    while not stop.is_set():
        reports = {j: LearnerReport(learner.evaluations, learner.learner.env_steps, learner.fitness,
                                    learner.at_budget) for j, learner in enumerate(population)}
        found = schedule.observe(reports, len(archive.archive))
        if found is None:  # every learner is at its budget
            break
        elites = exploit(archive, population, found, records) if found.exploit is not None else None
        records.round(round_row(found, elites, {"best_fitness": best_fitness(reports)}))
        # Optimize diversity in one learner: M archive agents, maximise J_D on states sampled from B
        owed = (found, schedule.phases_due) if found.diversify and diversity is not None else owed
        if owed is not None and diversity.ready and diversity_phase(archive, diversity, *owed, records):
            owed = None
        records.after_round(schedule, diversity)
        # Optimize reward in parallel learners (here one after the other), adding each B_j to B
        for learner in population:
            if learner.at_budget:
                continue
            for states in learner.train_round():
                if diversity is not None:
                    diversity.add_states(states)
            add_to_archive(archive, learner, records)
    records.after_round(schedule, diversity)


def add_to_archive(archive: ArchiveBook, learner: LocalLearner, records: SerialRecords) -> None:
    """add_to_archive(θ_j, A): evaluate the learner's policy and offer it; the archive decides on merit."""
    submission, state = learner.evaluate()
    reply = archive.submit(submission)
    if isinstance(reply, ErrorReply):  # outside the run's bounds: refused, the run goes on
        records.event("submission_refused", "learner", learner.index, reply.error)
        return
    learner.record(submission, reply)
    learner.save_checkpoint(state, submission)


def exploit(archive: ArchiveBook, population: list[LocalLearner], found: Round, records: SerialRecords) -> str:
    """Exploit A: the worst learner (EDO-CS: every learner) loads an archive agent whole, its weights,
    optimiser and normalisers. Returns the ids loaded, for rounds.csv."""
    plan = exploit_plan(records.config, len(population), found.exploit)
    chosen = archive.select(plan.select).elites
    for target, elite in zip(plan.targets, chosen, strict=False):
        population[target].exploit(archive.elite(elite.info.id).elites[0])
        records.exploited(target, found.number, elite.info)
    return " ".join(e.info.id for e in chosen[:len(plan.targets)])


def diversity_phase(archive: ArchiveBook, diversity: DiversityLearner, found: Round, phases_due: int,
                    records: SerialRecords) -> bool:
    """Sample M solutions from A (the top M, or the best of M clusters), maximise J_D over them, and
    add_to_archive each diversified agent: it enters only where it beats what is there. False while
    A holds fewer than M (as the public code: no phase before)."""
    population = records.config.population
    select = SelectRequest(mode=records.config.diversity_selection, k=population, parts="policy")
    elites = [e for e in archive.select(select).elites if diversity.fits(e)][:population]
    if len(elites) < population:
        return False
    try:
        phase = diversity.diversify(elites, found.number)
    except Exception:  # as the diversifier process: this round's phase is skipped, the run goes on
        log.exception("the phase of round %d failed on elites %s; skipped", found.number, [e.info.id for e in elites])
        records.event("phase_failed", "diversifier", 0, f"round {found.number}")
        return True
    inserted = 0
    for submission in phase.submissions:
        reply = archive.submit(submission)
        inserted += int(not isinstance(reply, ErrorReply) and reply.inserted)
    diversity.record(phase, inserted, phases_due)
    return True


def best_fitness(reports: dict[int, LearnerReport]) -> str:
    fitnesses = [r.fitness for r in reports.values() if r.fitness is not None]
    return f"{max(fitnesses):.6f}" if fitnesses else ""


def run_serial(config: RunConfig, run_dir: Path, stop: threading.Event | None = None,
               console: Console | None = None) -> Summary:
    """Run ``config`` in this process to its budget; the summary is also written to ``summary.json``."""
    stop, console = stop or threading.Event(), console or Console()
    paths = RunDir(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = RunLock(paths.coordinator_lock, "coordinator")  # one runner per run directory
    save_config(config, paths.config)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.learner.torch_threads)  # as in the workers; also keeps the run reproducible
    started, closing = time.time(), []
    try:
        archive = ArchiveBook(config.archive, paths.archive, seed=config.seed_for("archive"),
                              schema=AgentSchema.for_run(config))
        closing.append(archive)
        population = []
        for index in range(config.population):
            population.append(LocalLearner(config, index, run_dir, deterministic_ids=True))
            closing.append(population[-1])
        diversity = (DiversityLearner(config, run_dir, deterministic_ids=True)
                     if method_row(config.method).diversity_phase else None)
        closing.append(diversity)
        schedule = RoundSchedule(config, config.population)
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[archive]}"), TimeRemainingColumn(), console=console,
                      disable=not config.logging.progress) as progress:
            records = SerialRecords(config, run_dir, archive, population, progress)
            closing.append(records)
            algorithm_1(population, archive, diversity, schedule, records, stop)
        listing = archive.listing().model_dump(mode="json")
        records.live.final(listing, schedule.number, min(records.steps().values(), default=0))
        summary = Summary.of_run(
            config, [learner.learner.env_steps for learner in population], mode="serial",
            run_dir=shown_path(run_dir), stats=records.stats, rounds=schedule.number,
            exploitations=records.exploitations, diversity_phases_due=schedule.phases_due,
            diversity_phases=diversity.phase if diversity else 0, wall_s=time.time() - started,
            cpu_s=process_tree_cpu_s(), figures=finish_figures(run_dir, listing), source_revision=source_revision())
    finally:
        for part in reversed(closing):
            if part is not None:
                part.close()
        torch.set_num_threads(threads)
        lock.release()
    summary.save(run_dir)
    if config.logging.progress:
        console.print(summary_table(summary))
    return summary
