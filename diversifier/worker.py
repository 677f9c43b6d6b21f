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

import collections
import csv
import logging
import threading
import time
import uuid
from pathlib import Path

import gymnasium as gym
import numpy as np
import zenoh

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo import protocol
from pdo.config import RunConfig
from pdo.keys import RunKeys
from pdo.learner.evaluation import evaluate_policy
from pdo.process import run_worker, worker_arguments
from pdo.protocol import (
    AgentSubmission,
    DiversifierStatus,
    EliteBatchReply,
    EliteInfo,
    RoundStatus,
    SelectRequest,
    StateSample,
)
from pdo.protocol import SubmitReply as Reply
from pdo.transport import Latest, RefusedError, TransportError, publish, publisher, request

from .phase import diversify
from .schedule import OwedPhase, PhaseLedger

log = logging.getLogger(__name__)
PHASES_CSV = ("phase", "round", "rounds_skipped", "phases_due", "started_at", "ended_at", "agents", "logdet_before",
              "logdet_after", "inserted")


class DiversifierWorker:
    def __init__(self, config: RunConfig, run_dir: Path, session: zenoh.Session, stop: threading.Event) -> None:
        self.config, self.session, self.stop = config, session, stop
        self.keys = RunKeys(config.run_id)
        self.dir = run_dir / "diversifier"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.states = collections.deque(maxlen=config.diversity.state_buffer_size)
        self.samples = session.declare_subscriber(self.keys.learner_states_all, zenoh.handlers.FifoChannel(256))
        self.status_out = publisher(session, self.keys.diversifier_status)
        self.commands = session.declare_subscriber(self.keys.diversifier_command, zenoh.handlers.FifoChannel(16))
        self.rounds = Latest(session, self.keys.coordinator_round, RoundStatus)
        self.rng = np.random.default_rng(config.seed_for("diversifier"))
        probe = gym.make(config.env.id, **config.env.kwargs)
        self.spaces = (probe.observation_space, probe.action_space)
        probe.close()
        self.phase = 0
        self.ledger = PhaseLedger()
        path = self.dir / "phases.csv"
        if not path.exists():
            path.write_text(",".join(PHASES_CSV) + "\n")
        else:  # a restart goes on from where it was, owing no phase for rounds already answered
            with path.open(newline="") as handle:
                rows = list(csv.DictReader(handle))
            if rows:
                self.phase, self.ledger.answered_due = int(rows[-1]["phase"]) + 1, int(rows[-1]["phases_due"])

    def _drain_states(self) -> None:
        while (sample := self.samples.try_recv()) is not None:
            try:
                message = protocol.decode(sample.payload.to_bytes(), StateSample)
            except protocol.ProtocolError as exc:
                log.warning("dropped a bad state sample: %s", exc)
                continue
            self.states.extend(message.obs.to_numpy())

    def _stop_requested(self) -> bool:
        stop = False
        while (sample := self.commands.try_recv()) is not None:
            try:
                stop |= protocol.decode(sample.payload.to_bytes(), protocol.Command).action == "stop"
            except protocol.ProtocolError:
                continue
        return stop

    def _owed(self) -> OwedPhase | None:
        status = self.rounds.snapshot().get(self.keys.coordinator_round)
        return None if status is None else self.ledger.owed(status.phases_due, status.last_phase_round)

    def run(self) -> None:
        while not self.stop.is_set() and not self._stop_requested():
            self._drain_states()
            owed = self._owed()
            if owed is None or len(self.states) < self.config.diversity.states_per_batch or not self.run_phase(owed):
                time.sleep(0.2)

    def run_phase(self, owed: OwedPhase) -> bool:
        """The auxiliary phase of round ``owed.round``; False while the archive holds fewer than M."""
        population = self.config.population
        try:
            batch = request(self.session, self.keys.archive_select,
                            SelectRequest(mode=self.config.diversity_selection, k=population, parts="policy"),
                            EliteBatchReply, timeout=30.0)
        except TransportError as exc:
            log.info("archive not answering yet: %s", exc)
            return False
        if len(batch.elites) < population:  # as the public code: no phase before the archive holds M
            return False
        elites = batch.elites
        started = time.time()
        agents = [protocol.numpy_dict(e.state) for e in elites]
        result = diversify(self.config, agents, np.asarray(self.states), *self.spaces, self.rng)
        submitted = inserted = 0
        for elite, state, policy, normalizer in zip(elites, result.states, result.policies, result.normalizers,
                                                     strict=True):
            evaluation = evaluate_policy(self.config, policy, normalizer, None, seed=self.config.seed_for("eval"))
            descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
            info = EliteInfo(id=f"d{self.phase}-{uuid.uuid4().hex[:12]}", fitness=evaluation.fitness,
                             descriptor=descriptor, origin="diversity", learner=None, step=elite.info.step,
                             time=time.time())
            submission = AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state),
                                         parent=elite.info.id)
            inserted += self._submit(submission)
            submitted += 1
        ended = time.time()
        status = DiversifierStatus(phase=self.phase, round=owed.round, rounds_skipped=owed.skipped,
                                   started_at=started, ended_at=ended, agents=[e.info.id for e in elites],
                                   logdet_before=result.logdet_before, logdet_after=result.logdet_after,
                                   submitted=submitted, inserted=inserted)
        publish(self.status_out, status)
        with (self.dir / "phases.csv").open("a") as handle:
            handle.write(f"{self.phase},{owed.round},{owed.skipped},{owed.phases_due},{started:.3f},"
                         f"{ended:.3f},{len(agents)},{result.logdet_before:.6f},{result.logdet_after:.6f},"
                         f"{inserted}\n")
        self.phase += 1
        self.ledger.ran(owed)
        return True

    def _submit(self, submission: AgentSubmission, attempts: int = 20) -> bool:
        """Submit until acknowledged (the archive may be restarting); a stop ends the retries."""
        for attempt in range(attempts):
            if attempt and self.stop.is_set():
                break
            try:
                return request(self.session, self.keys.archive_submit, submission, Reply, timeout=10.0).inserted
            except RefusedError as exc:
                log.error("the archive refused diversified agent %s: %s", submission.request_id, exc)
                return False
            except TransportError as exc:
                log.warning("submission %s not acknowledged yet: %s", submission.request_id, exc)
                time.sleep(0.5)
        return False

    def close(self) -> None:
        self.rounds.close()
        self.samples.undeclare()
        self.commands.undeclare()
        self.status_out.undeclare()


def main(argv: list[str] | None = None) -> None:
    args = worker_arguments("pdo.diversifier.worker", __doc__.splitlines()[0]).parse_args(argv)

    def body(config: RunConfig, run_dir: Path, session: zenoh.Session, stop: threading.Event) -> None:
        worker = DiversifierWorker(config, run_dir, session, stop)
        try:
            worker.run()
        finally:
            worker.close()

    run_worker(args, "diversifier", 0, body)


if __name__ == "__main__":
    main()
