"""Reward-learner process: the paper's reward phase for learner ``i`` over Zenoh.

Loop: train one policy iteration; publish a sample of its rollout states (for the
diversifier) and its status; every ``eval_interval`` iterations evaluate and submit to the
archive (the coordinator counts these evaluations as rounds); obey the coordinator's commands
(exploit from an elite, reporting what was actually loaded; stop). Submissions wait in
``pending/`` on disk until the archive acknowledges them, and a checkpoint follows every
evaluation, so a killed learner restarts where it was and loses no evaluated agent. A full disk
is a pause: a submission that cannot be written is held in memory and submitted from there, and
written to ``pending/`` (then the checkpoint) once the disk takes writes again; the learner
trains on and its status names what could not be written (``disk_error``).

    python -m pdo.learner.worker --config RUN_DIR/config.yaml --index 0 [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from pathlib import Path

import numpy as np

from pdo.config import RunConfig
from pdo.config.methods import method_row
from pdo.config.user_packages import load_user_packages
from pdo.records.files import DISK_WAIT_S, atomic_write_bytes
from pdo.records.run_dir import RunDir
from pdo.records.run_lock import RunLock
from pdo.wire import protocol
from pdo.wire.bus import Bus, RefusedError, TransportError
from pdo.wire.keys import RunKeys
from pdo.wire.process import run_worker, worker_arguments
from pdo.wire.protocol import (
    AgentSubmission,
    ExploitReport,
    LearnerStatus,
    SelectRequest,
    StateSample,
)
from pdo.wire.wiring import connect, watch_liveliness

from .joint_term import JointTerm
from .local import LocalLearner

log = logging.getLogger(__name__)
#: at the end of a run, how long the archive's or the coordinator's liveliness token may be gone
#: before the learner stops waiting to submit (longer than a supervised restart of the archive;
#: the unacknowledged submissions stay on disk for the next start)
GONE_GRACE_S = 5.0
#: in the archive's answer to a batch it could not journal (archive_service/book.py: a full disk), and in
#: any receiver's answer when its handler raised (pdo/wire/bus.py): not a refusal of the agent, which is kept
#: and submitted again
NOT_STORED = ": not stored: "
INTERNAL_ERROR = ": internal error: "
#: submissions held in memory at most while the disk is full (the oldest go first beyond it)
UNSAVED_MAX = 100


class LearnerWorker:
    """Learner ``index`` behind its ports: a :class:`LocalLearner` (the reward phase, evaluations,
    exploitation), its submissions queued on disk until acknowledged, the coordinator's commands.

    ``begin`` / ``iterate`` / ``end`` are the steps of :meth:`run`. ``deterministic_ids``: see
    :class:`LocalLearner`."""

    def __init__(self, config: RunConfig, index: int, run_dir: Path, bus: Bus,
                 deterministic_ids: bool = False) -> None:
        self.config, self.index = config, index
        self.paths = RunDir(run_dir).learner(index)
        self.pending = self.paths.pending
        self.pending.mkdir(parents=True, exist_ok=True)
        # a full disk: submissions whose pending file could not be written, the checkpoint still to
        # write (state, info), and what failed
        self.unsaved: dict[str, AgentSubmission] = {}
        self._checkpoint_due: tuple[dict[str, np.ndarray], AgentSubmission] | None = None
        self._write_error: str | None = None
        self._retrying: set[str] = set()  # submissions already logged as not stored (one line each)
        # one learner per index and run directory: a resumed run's learner waits for the killed
        # coordinator's to save its state and go (it stops after zenoh.coordinator_timeout_s)
        self.lock = RunLock(self.paths.lock, f"learner {index}",
                            wait_s=(config.zenoh.coordinator_timeout_s or 0.0) + GONE_GRACE_S + 30.0)
        self.core = LocalLearner(config, index, run_dir, deterministic_ids)
        self.learner = self.core.learner
        self.restarted = self.core.restarted  # a resumed learner has submitted its checkpoint's weights
        self.from_archive = False  # a late joiner that started from an archive sample
        self.stopped = False  # told to stop by the coordinator
        keys = RunKeys(config.run_id)
        self.ports = connect(bus, "learner", keys, index)
        # the DvD methods step in a minibatch lockstep with the hub (learner/joint_term.py)
        lockstep = method_row(config.method).lockstep
        self.lockstep_ports = connect(bus, "lockstep_member", keys, index) if lockstep else None
        if self.lockstep_ports is not None:
            self.learner.joint_term = JointTerm(self.lockstep_ports, index, "jsd" if self.learner.discrete else "w2",
                                                timeout_s=2 * config.lockstep.gather_timeout_s + 10.0)
        # when the archive's or the coordinator's token vanished (absent: present, or never seen);
        # with the router gone, only the coordinator's token is seen to vanish
        self._gone_since: dict[str, float] = {}
        self._watches = watch_liveliness(bus, "learner", keys, self._on_token)  # the archive's and the coordinator's

    def _on_token(self, key: str, alive: bool) -> None:  # a transport thread: record only
        if alive:
            self._gone_since.pop(key, None)
        else:
            self._gone_since.setdefault(key, time.monotonic())

    # ------------------------------------------------------------------ the paper's loop

    @property
    def fitness(self) -> float | None:
        return self.core.fitness

    @property
    def progress(self):
        return self.core.progress

    @property
    def done(self) -> bool:
        return self.stopped or self.core.at_budget

    def run(self, stop: threading.Event) -> None:
        self.begin()
        while not self.done and not stop.is_set():
            self.iterate()
        self.end(stop=stop)

    def begin(self) -> None:
        """Algorithm 1 (and the public code) adds the untrained agents to the archive first: that
        evaluation is round 1, before any training."""
        if self.learner.iteration == 0 and not self.restarted and not self.from_archive:
            self._evaluate_and_queue()
            self._flush_pending()
            self._publish_status()

    def iterate(self) -> bool:
        """Obey the commands that came, then one policy iteration; True when it ended in an evaluation."""
        if self._handle_commands():
            self.stopped = True
            return False
        states, evaluated = self.core.iterate()
        self.ports.states.put(StateSample(learner=self.index, env_steps=self.learner.env_steps,
                                          obs=protocol.WireTensor.from_array(states)))
        if evaluated:
            self._evaluate_and_queue()
        self._flush_pending()
        self._publish_status()
        self.core.log_progress()
        return evaluated

    def train_to_next_evaluation(self) -> None:
        """One round of this learner: policy iterations up to its next evaluation (or its budget)."""
        while not self.done and not self.iterate():
            pass

    def end(self, flush_timeout: float = 30.0, stop: threading.Event | None = None) -> None:
        if self.learner.iteration != self.core.evaluated_at:  # trained since its last submission
            self._evaluate_and_queue()
        self._flush_pending(deadline=time.monotonic() + flush_timeout)
        self._wait_for_disk(stop)
        self._publish_status()
        if self.unsaved:  # the disk is still full, and the archive did not store them
            log.error("learner %d at its end: %s; %d evaluated agent(s) neither acknowledged nor on disk are lost "
                      "with this process", self.index, self._write_error, len(self.unsaved))
        elif self._checkpoint_due is not None:
            log.error("learner %d at its end: %s; a restart repeats the training since the last one on disk",
                      self.index, self._write_error)

    def _wait_for_disk(self, stop: threading.Event | None) -> None:
        """Submissions held in memory (a full disk) exist nowhere else: wait for the disk or the archive to
        take them, reporting each second; not past a stop signal, DISK_WAIT_S, or the archive's or the
        coordinator's going."""
        deadline = time.monotonic() + DISK_WAIT_S
        while self.unsaved and time.monotonic() < deadline and not (stop is not None and stop.is_set()):
            if self._gone():
                return
            self._publish_status()
            time.sleep(1.0)
            self._flush_pending()

    def _gone(self) -> bool:
        """The archive's or the coordinator's token has been gone longer than GONE_GRACE_S."""
        gone = min(self._gone_since.values(), default=None)
        return gone is not None and time.monotonic() - gone > GONE_GRACE_S

    def _handle_commands(self) -> bool:
        """Apply queued commands; True when told to stop."""
        for command in self.ports.commands.drain():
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
                reply = self.ports.ask("elite", timeout=30.0, elite_id=elite_id)
            except RefusedError as exc:  # evicted meanwhile: a fresh uniform sample instead
                detail = f"{elite_id} gone ({exc}); took another sample"
                reply = self.ports.ask("select", SelectRequest(mode="sample", k=1), timeout=30.0)
            self.core.exploit(reply.elites[0])  # another run's agent, or a forged one: ValueError, nothing changed
            loaded = reply.elites[0].info.id
        except (TransportError, ValueError, IndexError) as exc:
            detail = f"{detail}; {exc}" if detail else str(exc)
            log.warning("learner %d could not exploit %s: %s", self.index, elite_id, exc)
        self.ports.exploits.put(ExploitReport(learner=self.index, round=round_, requested=elite_id, loaded=loaded,
                                              fitness=self.fitness if loaded else None,
                                              env_steps=self.learner.env_steps, detail=detail[:1000]))
        return loaded

    def start_from_archive(self) -> None:
        """A learner that joins late starts from a uniform archive sample (when there is one)."""
        try:
            batch = self.ports.ask("select", SelectRequest(mode="sample", k=1), timeout=30.0)
        except TransportError as exc:
            log.warning("learner %d starts fresh: %s", self.index, exc)
            return
        if batch.elites:
            self.from_archive = self._exploit(batch.elites[0].info.id) is not None

    def _publish_status(self) -> None:
        learner = self.learner
        counters = learner.joint_term.counters if learner.joint_term is not None else None
        lockstep = {} if counters is None else {"lockstep_steps": counters.steps, "lockstep_missed": counters.missed,
                                                "lockstep_wait_s": counters.wait_s}
        self.ports.status.put(LearnerStatus(
            learner=self.index, env_steps=learner.env_steps, iteration=learner.iteration, fitness=self.fitness,
            evaluations=self.core.evaluations, finished=self.core.at_budget, time=time.time(),
            disk_error=self.disk_error, **lockstep))

    @property
    def disk_error(self) -> str | None:
        """What this learner cannot write now (a full disk), for its status; None when all is written.
        progress.csv gets a row every iteration: it tells whether the disk takes writes now (the rarer
        logs' failures are counted by their RunLog and logged)."""
        error = self._write_error or self.progress.error
        return None if error is None else error[:protocol.DISK_ERROR_MAX]

    def _evaluate_and_queue(self) -> None:
        submission, state = self.core.evaluate()
        if len(self.unsaved) >= UNSAVED_MAX:  # memory is bounded too: the oldest (least trained) goes
            dropped = next(iter(self.unsaved))
            del self.unsaved[dropped]
            log.error("learner %d: %d submissions held in memory; %s dropped", self.index, UNSAVED_MAX, dropped)
        self.unsaved[submission.info.id] = submission
        self._checkpoint_due = (state, submission)
        self._save_unsaved()

    def _save_unsaved(self) -> None:
        """Write the submissions held in memory to pending/, then the latest evaluation's checkpoint: only
        then, as a checkpoint tells a restart that its submission is safe. A full disk keeps both for the
        next try (every iteration); the learner never exits for it."""
        for agent_id, submission in list(self.unsaved.items()):
            path = self.pending / f"{agent_id}.msg"
            try:
                atomic_write_bytes(path, protocol.encode(submission))
            except OSError as exc:
                if not path.exists():  # else renamed into place; only the directory's fsync failed
                    self._cannot_write(f"pending submission {agent_id}", exc)
                    return
            del self.unsaved[agent_id]
        if self._checkpoint_due is not None:
            try:
                self.core.save_checkpoint(*self._checkpoint_due)
            except OSError as exc:
                self._cannot_write("checkpoint", exc)
                return
            self._checkpoint_due = None
        if self._write_error is not None:
            log.warning("learner %d: the disk takes writes again; what was held in memory is in %s",
                        self.index, self.pending)
            self._write_error = None

    def _cannot_write(self, what: str, exc: OSError) -> None:
        if self._write_error is None:  # one line an outage, not one an iteration
            log.warning("learner %d: cannot write the %s (%s); %d submission(s) held in memory, retried each "
                        "iteration", self.index, what, exc, len(self.unsaved))
        self._write_error = f"cannot write the {what}: {exc}"

    def _flush_pending(self, deadline: float | None = None) -> None:
        """Submit every unacknowledged agent, on disk and in memory; keep those the archive did not store."""
        while True:
            self._save_unsaved()
            self._submit_all()
            if self._checkpoint_due is not None and not self.unsaved:
                self._save_unsaved()  # the held ones were acknowledged: the checkpoint may follow now
            if deadline is None or not (self.unsaved or any(self.pending.glob("*.msg"))) or time.monotonic() > deadline:
                return
            if self._gone():
                log.warning("learner %d: %s gone; unacknowledged submissions stay in %s for the next start",
                            self.index, " and ".join(sorted(self._gone_since)), self.pending)
                return
            time.sleep(0.5)

    def _submit_all(self) -> None:
        """Each pending file, then each submission held in memory, until one is not stored."""
        for path in sorted(self.pending.glob("*.msg")):
            try:
                submission = protocol.decode(path.read_bytes(), AgentSubmission)
            except protocol.ProtocolError as exc:  # another build's file (docs/protocol.md)
                log.error("learner %d: pending submission %s cannot be read: %s", self.index, path.stem, exc)
                self._set_aside(path.stem, path)
                continue
            if not self._submit(submission, path):
                return
        for submission in list(self.unsaved.values()):
            if not self._submit(submission, None):
                return

    def _submit(self, submission: AgentSubmission, path: Path | None) -> bool:
        """One agent to the archive (``path``: its pending file, None: held in memory); False when the
        archive stores nothing now (no answer, a full disk): the rest wait for the next try too."""
        agent_id = submission.info.id
        try:
            reply = self.ports.ask("submit", submission, timeout=10.0)
        except RefusedError as exc:
            if NOT_STORED in str(exc) or INTERNAL_ERROR in str(exc):  # the archive's trouble, not the agent's
                self._not_stored(agent_id, exc)
                return INTERNAL_ERROR in str(exc)  # one agent's failure must not hold the others back
            log.error("learner %d: the archive refused submission %s: %s", self.index, agent_id, exc)
            self._set_aside(agent_id, path, submission)
            return True
        except TransportError as exc:
            self._not_stored(agent_id, exc)
            return False
        self._retrying.discard(agent_id)
        if path is None:
            del self.unsaved[agent_id]
        else:
            path.unlink()
        self.core.record(submission, reply)
        return True

    def _not_stored(self, agent_id: str, exc: Exception) -> None:
        if agent_id not in self._retrying:  # once, not at every try
            self._retrying.add(agent_id)
            log.warning("learner %d: submission %s not acknowledged yet, kept and retried (%s)", self.index, agent_id,
                        exc)

    def _set_aside(self, name: str, path: Path | None, submission: AgentSubmission | None = None) -> None:
        """A refused or unreadable submission: out of the retry queue, kept in refused/ for a look."""
        self.unsaved.pop(name, None)
        self._retrying.discard(name)
        target = self.paths.refused / f"{name}.msg"
        try:
            target.parent.mkdir(exist_ok=True)
            if path is not None:
                path.replace(target)
            elif submission is not None:
                atomic_write_bytes(target, protocol.encode(submission))
        except OSError as exc:  # a full disk: a file stays in pending/ (refused again later), memory is let go
            log.warning("learner %d: %s not moved to %s (%s)", self.index, name, target.parent, exc)

    def close(self) -> None:
        self.lock.release()
        self.core.close()
        self._watches.close()
        self.ports.close()
        if self.lockstep_ports is not None:
            self.lockstep_ports.close()


def main(argv: list[str] | None = None) -> None:
    parser = worker_arguments("pdo.learner.worker", __doc__.splitlines()[0])
    parser.add_argument("--index", type=int, required=True)
    parser.add_argument("--start-from-archive", action="store_true",
                        help="a late joiner: start from a uniform archive sample when the archive has one")
    args = parser.parse_args(argv)

    def body(config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event) -> None:
        load_user_packages(config.env)  # registers the user's env and descriptor before gymnasium.make
        worker = LearnerWorker(config, args.index, run_dir, bus)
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
