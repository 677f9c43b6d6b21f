"""Reward-learner process: the paper's reward phase for learner ``i`` over Zenoh.

Loop: train one policy iteration; publish a sample of its rollout states (for the
diversifier) and its status; every ``eval_interval`` iterations evaluate and submit to the
archive (the coordinator counts these evaluations as rounds); obey the coordinator's commands
(exploit from an elite, reporting what was actually loaded; stop). Submissions wait in
``pending/`` on disk until the archive acknowledges them, and a checkpoint follows every
evaluation, so a killed learner restarts where it was and loses no evaluated agent.

    python -m pdo.learner.worker --config RUN_DIR/config.yaml --index 0 [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import logging
import socket
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import zenoh

from pdo import protocol
from pdo.config import RunConfig
from pdo.files import atomic_write_bytes
from pdo.keys import RunKeys
from pdo.process import run_worker, worker_arguments
from pdo.protocol import (
    AgentSubmission,
    Command,
    EliteBatchReply,
    EliteInfo,
    ExploitReport,
    LearnerStatus,
    SelectRequest,
    StateSample,
    SubmitReply,
)
from pdo.transport import RefusedError, TransportError, publish, publisher, request

from .factory import make_learner
from .state import learner_state, load_checkpoint, load_learner_state, save_checkpoint

log = logging.getLogger(__name__)


class LearnerWorker:
    def __init__(self, config: RunConfig, index: int, run_dir: Path, session: zenoh.Session) -> None:
        self.config, self.index, self.session = config, index, session
        self.keys = RunKeys(config.run_id)
        self.dir = run_dir / "learners" / str(index)
        (self.dir / "pending").mkdir(parents=True, exist_ok=True)
        if not (self.dir / "submissions.csv").exists():  # what became of each evaluated agent
            (self.dir / "submissions.csv").write_text("id,env_steps,fitness,inserted,cell\n")
        self.learner = make_learner(config, config.seed_for("learner", index))
        self.fitness: float | None = None
        self.from_archive = False  # a late joiner that started from an archive sample
        self.restarted = (self.dir / "last.pdoc").exists()
        if self.restarted:
            load_learner_state(self.learner, load_checkpoint(self.dir / "last.pdoc"))
            log.info("learner %d resumed at %d env steps", index, self.learner.env_steps)
        # a checkpoint is written at each evaluation, so a resumed learner has submitted its weights
        self._evaluated_at = self.learner.iteration
        self.status_out = publisher(session, self.keys.learner_status(index))
        self.states_out = publisher(session, self.keys.learner_states(index))
        self.exploits_out = publisher(session, self.keys.learner_exploits(index))
        self.commands = session.declare_subscriber(self.keys.learner_command(index), zenoh.handlers.FifoChannel(64))
        self.rng = np.random.default_rng(config.seed_for("learner-states", index))

    # ------------------------------------------------------------------ the paper's loop

    def run(self, stop: threading.Event) -> None:
        budget = self.config.budget.env_steps_per_learner
        if self.learner.iteration == 0 and not self.restarted and not self.from_archive:
            # Algorithm 1 (and the public code) adds the untrained agents to the archive first:
            # that evaluation is round 1, before any training
            self._evaluate_and_queue()
            self._flush_pending()
            self._publish_status()
        while self.learner.env_steps < budget and not stop.is_set():
            if self._handle_commands():
                break
            rollout, _ = self.learner.train_iteration()
            self._publish_states(rollout.raw_obs)
            if self.learner.iteration % self.config.learner.eval_interval == 0:
                self._evaluate_and_queue()
            self._flush_pending()
            self._publish_status()
            with (self.dir / "progress.csv").open("a") as handle:  # training times, for overlap checks
                handle.write(f"{time.time():.3f},{self.learner.env_steps}\n")
        if self.learner.iteration != self._evaluated_at:  # trained since its last submission
            self._evaluate_and_queue()
        self._flush_pending(deadline=time.monotonic() + 30.0)
        self._publish_status()

    def _handle_commands(self) -> bool:
        """Apply queued commands; True when told to stop."""
        while (sample := self.commands.try_recv()) is not None:
            try:
                command = protocol.decode(sample.payload.to_bytes(), Command)
            except protocol.ProtocolError as exc:
                log.warning("learner %d ignored a bad command: %s", self.index, exc)
                continue
            if command.action == "stop":
                return True
            self._exploit(command.elite_id, command.round)
        return False

    def _exploit(self, elite_id: str, round_: int | None = None) -> str | None:
        """PBT exploitation: take an archive agent's weights, optimiser and normalisers.

        The coordinator chose ``elite_id`` from the ids alone; if that elite has been evicted
        since, another uniform sample is taken. The outcome goes to the coordinator either way.
        Returns the id of the elite loaded, or None."""
        loaded, detail = None, ""
        try:
            try:
                reply = request(self.session, self.keys.archive_elite(elite_id), None, EliteBatchReply, timeout=30.0)
            except RefusedError as exc:  # evicted meanwhile: a fresh uniform sample instead
                detail = f"{elite_id} gone ({exc}); took another sample"
                reply = request(self.session, self.keys.archive_select, SelectRequest(mode="sample", k=1),
                                EliteBatchReply, timeout=30.0)
            elite = reply.elites[0]
            load_learner_state(self.learner, protocol.numpy_dict(elite.state), exploit=True)
            loaded, self.fitness = elite.info.id, elite.info.fitness
            with (self.dir / "exploits.log").open("a") as handle:
                handle.write(f"{time.time():.3f} {self.learner.env_steps} {loaded}\n")
            log.info("learner %d exploited elite %s", self.index, loaded)
        except (TransportError, ValueError, IndexError) as exc:
            detail = f"{detail}; {exc}" if detail else str(exc)
            log.warning("learner %d could not exploit %s: %s", self.index, elite_id, exc)
        publish(self.exploits_out, ExploitReport(learner=self.index, round=round_, requested=elite_id, loaded=loaded,
                                                 fitness=self.fitness if loaded else None,
                                                 env_steps=self.learner.env_steps, detail=detail[:1000]))
        return loaded

    def start_from_archive(self) -> None:
        """A learner that joins late starts from a uniform archive sample (when there is one)."""
        try:
            batch = request(self.session, self.keys.archive_select, SelectRequest(mode="sample", k=1),
                            EliteBatchReply, timeout=30.0)
        except TransportError as exc:
            log.warning("learner %d starts fresh: %s", self.index, exc)
            return
        if batch.elites:
            self.from_archive = self._exploit(batch.elites[0].info.id) is not None

    def _publish_states(self, raw_obs: np.ndarray) -> None:
        flat = raw_obs.reshape(-1, raw_obs.shape[-1])
        count = min(len(flat), self.config.diversity.states_per_batch)
        chosen = flat[self.rng.choice(len(flat), size=count, replace=False)]
        publish(self.states_out, StateSample(learner=self.index, env_steps=self.learner.env_steps,
                                             obs=protocol.WireTensor.from_array(chosen.astype(np.float32))))

    def _publish_status(self) -> None:
        learner = self.learner
        publish(self.status_out, LearnerStatus(
            learner=self.index, env_steps=learner.env_steps, iteration=learner.iteration, fitness=self.fitness,
            evaluations=learner.iteration // self.config.learner.eval_interval + 1,  # + the one before training
            finished=learner.env_steps >= self.config.budget.env_steps_per_learner, time=time.time()))

    def _evaluate_and_queue(self) -> None:
        self._evaluated_at = self.learner.iteration
        evaluation = self.learner.evaluate()
        self.fitness = evaluation.fitness
        descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
        info = EliteInfo(id=f"l{self.index}-{uuid.uuid4().hex[:12]}", fitness=evaluation.fitness, descriptor=descriptor,
                         origin="reward", learner=self.index, step=self.learner.env_steps, time=time.time())
        state = learner_state(self.learner)
        submission = AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state),
                                     state_version=self.learner.iteration)
        atomic_write_bytes(self.dir / "pending" / f"{info.id}.msg", protocol.encode(submission))
        save_checkpoint(state, self.dir / "last.pdoc")

    def _flush_pending(self, deadline: float | None = None) -> None:
        """Submit every unacknowledged agent; keep those the archive did not answer."""
        while True:
            for path in sorted((self.dir / "pending").glob("*.msg")):
                try:
                    submission = protocol.decode(path.read_bytes(), AgentSubmission)
                    reply = request(self.session, self.keys.archive_submit, submission, SubmitReply, timeout=10.0)
                    path.unlink()
                    self._record_outcome(submission, reply)
                except RefusedError as exc:  # kept on disk for a look, out of the retry queue
                    log.error("learner %d: the archive refused submission %s: %s", self.index, path.stem, exc)
                    (self.dir / "refused").mkdir(exist_ok=True)
                    path.replace(self.dir / "refused" / path.name)
                except TransportError as exc:
                    log.warning("learner %d: submission %s not acknowledged yet (%s)", self.index, path.stem, exc)
                    break
            if deadline is None or not any((self.dir / "pending").glob("*.msg")) or time.monotonic() > deadline:
                return
            time.sleep(0.5)

    def _record_outcome(self, submission: AgentSubmission, reply: SubmitReply) -> None:
        info, cell = submission.info, "" if reply.cell is None else reply.cell
        with (self.dir / "submissions.csv").open("a") as handle:
            handle.write(f"{info.id},{info.step},{info.fitness:.6f},{int(reply.inserted)},{cell}\n")

    def close(self) -> None:
        self.learner.close()
        self.commands.undeclare()
        self.status_out.undeclare()
        self.states_out.undeclare()
        self.exploits_out.undeclare()


def main(argv: list[str] | None = None) -> None:
    parser = worker_arguments("pdo.learner.worker", __doc__.splitlines()[0])
    parser.add_argument("--index", type=int, required=True)
    parser.add_argument("--start-from-archive", action="store_true",
                        help="a late joiner: start from a uniform archive sample when the archive has one")
    args = parser.parse_args(argv)

    def body(config: RunConfig, run_dir: Path, session: zenoh.Session, stop: threading.Event) -> None:
        worker = LearnerWorker(config, args.index, run_dir, session)
        if args.start_from_archive and not worker.restarted:
            worker.start_from_archive()
        try:
            worker.run(stop)
        finally:
            worker.close()
        log.info("learner %d done on %s", args.index, socket.gethostname())

    run_worker(args, "learner", args.index, body)


if __name__ == "__main__":
    main()
