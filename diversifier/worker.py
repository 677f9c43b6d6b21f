"""Diversifier process: PDO's auxiliary phase in a loop of its own, never blocking the learners.

One phase per round that calls for it (the coordinator counts rounds and publishes them in
``RoundStatus``; see coordinator/rounds.py). A phase: take the top M (grid archives: the best
of each of M k-means clusters) archive agents, only their policy and observation statistics,
draw states from the learners' recent rollouts, run :func:`diversify`, evaluate every
diversified agent and submit its policy part with its parent's id, origin ``diversity``; the
archive completes it from the parent and admits it only on merit. A round that calls for a
phase while one is still running is skipped, not queued: the next phase works on the newest
archive and states, and ``phases.csv`` counts the skipped rounds. Phase times, rounds and
log-determinants go to ``diversifier/status`` and to ``RUN_DIR/diversifier/phases.csv``.

    python -m pdo.diversifier.worker --config RUN_DIR/config.yaml [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from pdo.config import RunConfig
from pdo.config.user_packages import load_user_packages
from pdo.wire.bus import Bus, RefusedError, TransportError
from pdo.wire.keys import RunKeys
from pdo.wire.process import run_worker, worker_arguments
from pdo.wire.protocol import AgentSubmission, SelectRequest
from pdo.wire.wiring import connect

from .local import DiversityLearner
from .schedule import OwedPhase, PhaseLedger

log = logging.getLogger(__name__)


class DiversifierWorker:
    """The diversity learner behind its ports. ``step`` is one turn of :meth:`run`: take in state
    samples, and run the phase the rounds owe once there are enough states.
    ``deterministic_ids``: see :class:`DiversityLearner`."""

    def __init__(self, config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event,
                 deterministic_ids: bool = False) -> None:
        self.config, self.stop = config, stop
        self.core = DiversityLearner(config, run_dir, deterministic_ids)
        self.ports = connect(bus, "diversifier", RunKeys(config.run_id))
        self.ledger = PhaseLedger(self.core.answered_due)
        self.stopped = False
        self.failed_phases = 0  # phases that raised (logged, their round skipped)

    @property
    def phase(self) -> int:
        return self.core.phase

    @property
    def last_status(self):
        return self.core.last_status

    def _drain_states(self) -> None:
        for message in self.ports.states.drain():
            if message.obs.shape[1] != self.core.width:  # another run's learner, or a forged sample
                log.warning("diversifier: skipped a state sample of width %d from learner %d (this run's: %d)",
                            message.obs.shape[1], message.learner, self.core.width)
                continue
            self.core.add_states(message.obs.to_numpy())

    def _stop_requested(self) -> bool:
        return any(command.action == "stop" for command in self.ports.commands.drain())

    def _owed(self) -> OwedPhase | None:
        status = self.ports.rounds.snapshot().get(self.ports.keys.coordinator_round)
        return None if status is None else self.ledger.owed(status.phases_due, status.last_phase_round)

    def run(self) -> None:
        while not self.stop.is_set() and not self.stopped:
            if not self.step():
                time.sleep(0.2)

    def step(self) -> bool:
        """Take in what arrived; run the owed phase if there is one; True when a phase ran."""
        if self._stop_requested():
            self.stopped = True
            return False
        self._drain_states()
        owed = self._owed()
        if owed is None or not self.core.ready:
            return False
        return self.run_phase(owed)

    def run_phase(self, owed: OwedPhase) -> bool:
        """The auxiliary phase of round ``owed.round``; False while the archive holds fewer than M."""
        population = self.config.population
        try:
            elites = self._select(population)
        except TransportError as exc:
            log.info("archive not answering yet: %s", exc)
            return False
        if len(elites) < population:  # as the public code: no phase before the archive holds M
            return False
        try:
            phase = self.core.diversify(elites, owed.round)
        except Exception:  # one agent must never end the role: this round's phase is skipped, the next one runs
            self.failed_phases += 1
            log.exception("diversifier: the phase of round %d failed on elites %s; skipped", owed.round,
                          [e.info.id for e in elites])
            self.ledger.ran(owed)
            return False
        inserted = sum(self._submit(submission) for submission in phase.submissions)
        status = self.core.record(phase, inserted, owed.phases_due, owed.skipped, self.ports.states.misattributed)
        self.ports.status.put(status)
        self.ledger.ran(owed)
        return True

    def _select(self, population: int) -> list:
        """The phase's M elites. One that does not fit is skipped, and as many more are asked for once,
        so that absurd elites at the top cannot hold every phase (TransportError: no archive)."""
        k = population
        while True:
            batch = self.ports.ask("select", SelectRequest(mode=self.config.diversity_selection, k=k,
                                                           parts="policy"), timeout=30.0)
            elites = [e for e in batch.elites if self.core.fits(e)]
            skipped = len(batch.elites) - len(elites)
            if len(elites) >= population or skipped == 0 or k > population:
                return elites[:population]
            k = min(population + skipped, 4096)

    def _submit(self, submission: AgentSubmission, attempts: int = 20) -> bool:
        """Submit until acknowledged (the archive may be restarting); a stop ends the retries."""
        for attempt in range(attempts):
            if attempt and self.stop.is_set():
                break
            try:
                return self.ports.ask("submit", submission, timeout=10.0).inserted
            except RefusedError as exc:
                log.error("the archive refused diversified agent %s: %s", submission.request_id, exc)
                return False
            except TransportError as exc:
                log.warning("submission %s not acknowledged yet: %s", submission.request_id, exc)
                time.sleep(0.5)
        return False

    def close(self) -> None:
        self.ports.close()
        self.core.close()


def main(argv: list[str] | None = None) -> None:
    args = worker_arguments("pdo.diversifier.worker", __doc__.splitlines()[0]).parse_args(argv)

    def body(config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event) -> None:
        load_user_packages(config.env)  # registers the user's env and descriptor before gymnasium.make
        worker = DiversifierWorker(config, run_dir, bus, stop)
        try:
            worker.run()
        finally:
            worker.close()

    run_worker(args, "diversifier", 0, body)


if __name__ == "__main__":
    main()
