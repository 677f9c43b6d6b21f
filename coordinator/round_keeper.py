"""The coordinator's part of Algorithm 1 on its ports: count rounds, order exploitation, announce phases.

Both runners use it. In the service it runs in the coordinator's loop; in the serial runner it is
called once per round. It reads the learners' statuses, decides with :class:`RoundSchedule`
(pure), chooses the replacing elite from ids alone (the learner fetches the state itself, so no
weights pass through here), publishes the exploit command and ``RoundStatus``, and writes
``rounds.csv`` and the exploitation lines of ``events.csv``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pdo.algorithms.bandits import LambdaSchedule, make_bandit
from pdo.config import RunConfig
from pdo.config.methods import method_row
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog, read_rows
from pdo.wire.bus import TransportError
from pdo.wire.identity import by_learner
from pdo.wire.protocol import ArchiveStatsReply, BanditInfo, Command, LearnerStatus, RoundStatus
from pdo.wire.wiring import Ports

from .rounds import LearnerReport, Round, RoundSchedule, exploit_plan

log = logging.getLogger(__name__)
ROUNDS = ("round", "time", "env_steps", "archive_size", "started", "exploit_learner", "exploit_elite", "diversify",
          "best_fitness", "bandit_reward", "lambda")
EVENTS = ("time", "event", "role", "index", "detail")
Event = Callable[..., None]


def write_event(events: RunLog, event: str, role: str = "", index: int | str | None = "", detail: str = "") -> None:
    """One line of events.csv (exploitations, restarts, joins), stamped now."""
    events.write({"time": f"{time.time():.3f}", "event": event, "role": role, "index": index, "detail": detail})


def round_row(found: Round, elites: str | None, bandit: dict) -> dict:
    """rounds.csv's line of a reached round: ``elites``, the ids the exploitation loads (space-separated);
    ``bandit``: the round's best fitness, and the DvD methods' bandit reward and lambda."""
    return {"round": found.number, "time": f"{time.time():.3f}", "env_steps": found.env_steps,
            "archive_size": found.archive_size, "started": int(found.started), "exploit_learner": found.exploit,
            "exploit_elite": elites, "diversify": int(found.diversify), **bandit}


class RoundKeeper:
    def __init__(self, config: RunConfig, ports: Ports, run_dir: Path, event: Event) -> None:
        self.config, self.ports, self.event = config, ports, event
        self.schedule = RoundSchedule(config, config.population)
        self.rounds = RunLog(RunDir(run_dir).rounds, ROUNDS)
        self.exploitations = 0  # reported by the learners as done
        self.pending_exploits: set[int] = set()  # rounds whose exploit command is not reported on yet
        self.stats: ArchiveStatsReply | None = None
        self._announced = 0.0
        # the DvD methods' lambda, one bandit update per round (pdo/algorithms/bandits.py); None for the others
        self.lambdas = (LambdaSchedule(make_bandit(config.bandit.algorithm, config.bandit.arms,
                                                   np.random.default_rng(config.seed_for("bandit")),
                                                   config.bandit.ucb_c))
                        if method_row(config.method).lockstep else None)
        self.bandit_reward: int | None = None  # the latest round's reward to the bandit

    def resume(self) -> int:
        """Take up the rounds of ``rounds.csv`` (a resumed run); returns how many there were.

        For the configured population, round k is every learner's k-th evaluation, so the marks
        are the rounds' count; the bandit starts afresh (its state is not logged)."""
        rounds = [Round(int(row["round"]), int(row["env_steps"]), int(row["archive_size"]), row["started"] == "1",
                        int(row["exploit_learner"]) if row["exploit_learner"] else None, row["diversify"] == "1")
                  for row in read_rows(self.rounds.path)]
        self.schedule.restore(rounds)
        return len(rounds)

    @property
    def weight(self) -> float:
        """lambda for the training that follows (0 for methods without the joint term)."""
        return 0.0 if self.lambdas is None else self.lambdas.value

    def bandit_info(self) -> BanditInfo | None:
        if self.lambdas is None:
            return None
        state = self.lambdas.bandit.state()
        state.pop("lambda")
        return BanditInfo(arms=self.lambdas.bandit.arms, weight=self.lambdas.value, **state)

    @property
    def population(self) -> int:
        return self.schedule.population

    def statuses(self) -> dict[int, LearnerStatus]:
        """The newest status per learner, by the index its key names (the login's), never its body's."""
        return by_learner(self.ports.statuses.snapshot())

    def learner_steps(self) -> dict[int, int]:
        return {index: s.env_steps for index, s in self.statuses().items()}

    def update(self, announce_every: float | None = 1.0) -> Round | None:
        """Count a round when every learner has reported a new evaluation; exploit when it says so.

        ``RoundStatus`` goes out on a new round, and every ``announce_every`` seconds besides (a
        late subscriber learns it too); None: only on a new round."""
        reports = {index: LearnerReport(s.evaluations, s.env_steps, s.fitness, s.finished)
                   for index, s in self.statuses().items()}
        # a joiner beyond M counts from its first report on (one that never reports holds no round),
        # and only next to the others: rounds wait for every index below the largest
        while self.schedule.population in reports and self.schedule.population < self.config.max_population:
            self.schedule.grow(self.schedule.population + 1)
        found = self.schedule.observe(reports, self._archive_size()) if self.schedule.reached(reports) else None
        if found is not None:
            elite = self._exploit(found) if found.exploit is not None else None
            self.rounds.write(round_row(found, elite, self._bandit_round(reports)))
        now = time.monotonic()
        if found is not None or (announce_every is not None and now - self._announced >= announce_every):
            self.ports.round.put(self.round_status())
            self._announced = now
        self.read_exploit_reports()
        return found

    def _bandit_round(self, reports: dict[int, LearnerReport]) -> dict:
        """The round's bandit update: rewarded when the round's best fitness beats the previous round's."""
        fitnesses = [r.fitness for r in reports.values() if r.fitness is not None]
        if not fitnesses:
            return {}
        best = max(fitnesses)
        if self.lambdas is None:
            return {"best_fitness": f"{best:.6f}"}
        previous = self.lambdas.last_best
        weight = self.lambdas.round(fitnesses)
        reward = "" if previous is None else int(best > previous)
        self.bandit_reward = None if previous is None else int(best > previous)
        return {"best_fitness": f"{best:.6f}", "bandit_reward": reward, "lambda": weight}

    def _archive_size(self) -> int:
        """A fresh count: the round's start depends on it."""
        stats = self.refresh_stats()
        return 0 if stats is None else stats.num_elites

    def refresh_stats(self) -> ArchiveStatsReply | None:
        try:
            self.stats = self.ports.ask("archive_stats", timeout=2.0)
        except TransportError:
            return None
        return self.stats

    def _exploit(self, found: Round) -> str | None:
        """Ask for the replacing elites by id alone (:func:`exploit_plan` decides which); each learner
        fetches its state itself."""
        plan = exploit_plan(self.config, self.population, found.exploit)
        try:
            batch = self.ports.ask("select", plan.select, timeout=30.0)
        except TransportError as exc:
            self.event("exploit_failed", "learner", found.exploit, f"round {found.number}: {exc}")
            return None
        if not batch.elites:
            self.event("exploit_failed", "learner", found.exploit, f"round {found.number}: the archive is empty")
            return None
        for learner, elite in zip(plan.targets, batch.elites, strict=False):
            self.ports.learner_commands[learner].put(Command(
                action="exploit", elite_id=elite.info.id, round=found.number, reason=plan.reason))
        self.pending_exploits.add(found.number)
        return " ".join(e.info.id for e in batch.elites[:len(plan.targets)])

    def read_exploit_reports(self) -> None:
        """events.csv records each exploitation as the learner carried it out (or why it could not)."""
        for report in self.ports.exploits.drain():
            where = f"round {report.round}" if report.round is not None else "joining"
            self.pending_exploits.discard(report.round)
            if report.loaded is None:
                self.event("exploit_failed", "learner", report.learner, f"{where}: {report.requested}: {report.detail}")
                continue
            self.exploitations += 1
            note = "" if report.loaded == report.requested else f" (instead of {report.requested}: {report.detail})"
            fitness = "" if report.fitness is None else f" fitness {report.fitness:.2f}"
            self.event("exploit", "learner", report.learner, f"{where}: {report.loaded}{fitness}{note}")

    def report_unfinished(self) -> None:
        """Exploit commands that came after the learner's last iteration."""
        self.read_exploit_reports()
        for number in sorted(self.pending_exploits):
            found = self.schedule.rounds[number - 1]
            self.event("exploit_not_done", "learner", found.exploit, f"round {number}: the learner finished first")

    def round_status(self) -> RoundStatus:
        rounds = self.schedule.rounds
        due = [r.number for r in rounds if r.diversify]
        return RoundStatus(round=len(rounds), env_steps=rounds[-1].env_steps if rounds else 0,
                           started=bool(rounds) and rounds[-1].started, phases_due=len(due),
                           last_phase_round=due[-1] if due else None, exploitations=self.schedule.exploitations)

    def close(self) -> None:
        self.rounds.close()
