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
import logging
import math
import threading
import time
import uuid
from pathlib import Path

import gymnasium as gym
import numpy as np

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo import protocol
from pdo.agent.evaluation import evaluate_policy
from pdo.agent.schema import AgentSchema
from pdo.bus import Bus, RefusedError, TransportError
from pdo.config import RunConfig
from pdo.keys import RunKeys
from pdo.process import run_worker, worker_arguments
from pdo.protocol import AgentSubmission, DiversifierStatus, EliteInfo, SelectRequest
from pdo.run_dir import RunDir
from pdo.runlog import RunLog, read_rows
from pdo.user_packages import load_user_packages
from pdo.wiring import connect

from .phase import diversify
from .schedule import OwedPhase, PhaseLedger

log = logging.getLogger(__name__)
PHASES_CSV = ("phase", "round", "rounds_skipped", "phases_due", "started_at", "ended_at", "agents", "logdet_before",
              "logdet_after", "inserted", "det_after", "grad_norm", "distance_before", "distance_after")


class DiversifierWorker:
    """The diversity learner. ``step`` is one turn of :meth:`run`: take in state samples, and run
    the phase the rounds owe once there are enough states; the serial runner calls it each round.
    ``deterministic_ids`` names diversified agents by phase and slot instead of a random id."""

    def __init__(self, config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event,
                 deterministic_ids: bool = False) -> None:
        self.config, self.stop, self.deterministic_ids = config, stop, deterministic_ids
        self.paths = RunDir(run_dir).diversifier
        self.paths.root.mkdir(parents=True, exist_ok=True)
        self.states = collections.deque(maxlen=config.diversity.state_buffer_size)
        self.ports = connect(bus, "diversifier", RunKeys(config.run_id))
        self.rng = np.random.default_rng(config.seed_for("diversifier"))
        probe = gym.make(config.env.id, **config.env.kwargs)
        self.spaces = (probe.observation_space, probe.action_space)
        probe.close()
        self.schema = AgentSchema.build(config, *self.spaces)
        self.phase = 0
        self.ledger = PhaseLedger()
        rows = read_rows(self.paths.phases)
        if rows:  # a restart goes on from where it was, owing no phase for rounds already answered
            self.phase, self.ledger.answered_due = int(rows[-1]["phase"]) + 1, int(rows[-1]["phases_due"])
        # TensorBoard: each phase's log-determinants, keyed by the round it answers
        self.phases = RunLog(self.paths.phases, PHASES_CSV, self.paths.tb if config.logging.tensorboard else None)
        self.stopped = False
        self.failed_phases = 0  # phases that raised (logged, their round skipped)
        self.last_status: DiversifierStatus | None = None  # the serial runner's metrics read it

    def _drain_states(self) -> None:
        width = int(np.prod(self.spaces[0].shape))
        for message in self.ports.states.drain():
            if message.obs.shape[1] != width:  # another run's learner, or a forged sample
                log.warning("diversifier: skipped a state sample of width %d from learner %d (this run's: %d)",
                            message.obs.shape[1], message.learner, width)
                continue
            self.states.extend(message.obs.to_numpy())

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
        if owed is None or len(self.states) < self.config.diversity.states_per_batch:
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
        started = time.time()
        try:
            result, submissions = self._diversify(elites)
        except Exception:  # one agent must never end the role: this round's phase is skipped, the next one runs
            self.failed_phases += 1
            log.exception("diversifier: the phase of round %d failed on elites %s; skipped", owed.round,
                          [e.info.id for e in elites])
            self.ledger.ran(owed)
            return False
        submitted = len(submissions)
        inserted = sum(self._submit(submission) for submission in submissions)
        ended = time.time()
        grad_norm = float(np.mean(result.grad_norms)) if result.grad_norms else None  # over the phase's steps
        self.last_status = DiversifierStatus(
            phase=self.phase, round=owed.round, rounds_skipped=owed.skipped, started_at=started, ended_at=ended,
            agents=[e.info.id for e in elites], logdet_before=result.logdet_before,
            logdet_after=result.logdet_after, submitted=submitted, inserted=inserted, grad_norm=grad_norm,
            distance_after=result.distance_after, misattributed=self.ports.states.misattributed)
        self.ports.status.put(self.last_status)
        self.phases.write({
            "phase": self.phase, "round": owed.round, "rounds_skipped": owed.skipped, "phases_due": owed.phases_due,
            "started_at": f"{started:.3f}", "ended_at": f"{ended:.3f}", "agents": len(elites),
            "logdet_before": f"{result.logdet_before:.6f}", "logdet_after": f"{result.logdet_after:.6f}",
            "inserted": inserted, "det_after": f"{math.exp(result.logdet_after):.6g}",
            "grad_norm": "" if grad_norm is None else f"{grad_norm:.6g}",
            "distance_before": f"{result.distance_before:.6g}", "distance_after": f"{result.distance_after:.6g}"})
        self.phases.scalars({"diversifier/logdet_before": result.logdet_before,
                             "diversifier/det_after": math.exp(result.logdet_after),
                             "diversifier/grad_norm": grad_norm or 0.0,
                             "diversifier/action_distance_before": result.distance_before,
                             "diversifier/action_distance_after": result.distance_after,
                             "diversifier/logdet_after": result.logdet_after,
                             "diversifier/logdet_gain": result.logdet_after - result.logdet_before,
                             "diversifier/inserted": float(inserted)}, owed.round)
        self.phase += 1
        self.ledger.ran(owed)
        return True

    def _select(self, population: int) -> list:
        """The phase's M elites. One that does not fit is skipped, and as many more are asked for once,
        so that absurd elites at the top cannot hold every phase (TransportError: no archive)."""
        k = population
        while True:
            batch = self.ports.ask("select", SelectRequest(mode=self.config.diversity_selection, k=k,
                                                           parts="policy"), timeout=30.0)
            elites = [e for e in batch.elites if self._fits(e)]
            skipped = len(batch.elites) - len(elites)
            if len(elites) >= population or skipped == 0 or k > population:
                return elites[:population]
            k = min(population + skipped, 4096)

    def _diversify(self, elites: list) -> tuple:
        """The phase itself and the evaluation of its agents: (PhaseResult, their submissions)."""
        agents = [protocol.numpy_dict(e.state) for e in elites]
        result = diversify(self.config, agents, np.asarray(self.states), *self.spaces, self.rng)
        submissions = []
        for slot, (elite, state, policy, normalizer) in enumerate(
                zip(elites, result.states, result.policies, result.normalizers, strict=True)):
            evaluation = evaluate_policy(self.config, policy, normalizer, None, seed=self.config.seed_for("eval"))
            descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
            suffix = str(slot) if self.deterministic_ids else uuid.uuid4().hex[:12]
            info = EliteInfo(id=f"d{self.phase}-{suffix}", fitness=evaluation.fitness, descriptor=descriptor,
                             origin="diversity", learner=None, step=elite.info.step, time=time.time())
            submissions.append(AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state),
                                               parent=elite.info.id))
        return result, submissions

    def _fits(self, elite) -> bool:
        """An elite whose policy part is not this run's layout (another run's, a forged one), or whose
        values make no sense (a normaliser that never counted, weights of 3e38), is skipped."""
        try:
            self.schema.check_state(elite.state, part="policy")
            return True
        except ValueError as exc:
            log.warning("diversifier: skipped elite %s: %s", elite.info.id, exc)
            return False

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
        self.phases.close()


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
