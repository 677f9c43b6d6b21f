"""Diversifier process: PDO's auxiliary phase in a loop of its own, never blocking the learners.

Each phase: take the top M (or clustered M) archive agents, draw states from the learners'
recent rollouts, run :func:`diversify`, evaluate every diversified agent and submit it with
origin ``diversity``; the archive admits it only on merit. Phase start and end times go to
``diversifier/status`` and to ``RUN_DIR/diversifier/phases.csv``.

    python -m pdo.diversifier.worker --config RUN_DIR/config.yaml [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import collections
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
from pdo.protocol import AgentSubmission, DiversifierStatus, EliteBatchReply, EliteInfo, SelectRequest, StateSample
from pdo.protocol import SubmitReply as Reply
from pdo.transport import RefusedError, TransportError, publish, publisher, request

from .phase import diversify

log = logging.getLogger(__name__)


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
        self.rng = np.random.default_rng(config.seed_for("diversifier"))
        probe = gym.make(config.env.id, **config.env.kwargs)
        self.spaces = (probe.observation_space, probe.action_space)
        probe.close()
        self.phase = 0
        if not (self.dir / "phases.csv").exists():
            header = "phase,started_at,ended_at,agents,logdet_before,logdet_after,inserted\n"
            (self.dir / "phases.csv").write_text(header)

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

    def run(self) -> None:
        while not self.stop.is_set() and not self._stop_requested():
            self._drain_states()
            if len(self.states) < self.config.diversity.states_per_batch or not self.run_phase():
                time.sleep(0.2)

    def run_phase(self) -> bool:
        """One auxiliary phase; False while the archive is empty."""
        mode = "clustered" if self.config.diversity.selection == "clustered" else "top"
        try:
            batch = request(self.session, self.keys.archive_select,
                            SelectRequest(mode=mode, k=self.config.population), EliteBatchReply, timeout=30.0)
        except TransportError as exc:
            log.info("archive not answering yet: %s", exc)
            return False
        if not batch.elites:
            return False
        # fewer elites than M: the population is padded with copies, which the surrogate
        # determinant (positive definite even for identical agents) pushes apart
        elites = [batch.elites[i % len(batch.elites)] for i in range(max(2, self.config.population))]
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
            submission = AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state))
            inserted += self._submit(submission)
            submitted += 1
        ended = time.time()
        status = DiversifierStatus(phase=self.phase, started_at=started, ended_at=ended,
                                   agents=[e.info.id for e in elites], logdet_before=result.logdets[0],
                                   logdet_after=result.logdets[-1], submitted=submitted, inserted=inserted)
        publish(self.status_out, status)
        with (self.dir / "phases.csv").open("a") as handle:
            handle.write(f"{self.phase},{started:.3f},{ended:.3f},{len(agents)},{result.logdets[0]:.6f},"
                         f"{result.logdets[-1]:.6f},{inserted}\n")
        self.phase += 1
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
