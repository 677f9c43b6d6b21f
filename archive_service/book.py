"""The archive service's logic without transport: submissions in, replies out, nothing lost.

* Every accepted submission is journaled (fsync) before it is acknowledged; snapshots of the
  whole archive are atomic and truncate the journal; on start the last snapshot is loaded and
  the journal replayed. So an acknowledged elite survives the service being killed.
* Submissions are idempotent: the elite id is the submission's ``request_id``, so a sender
  that retries after a lost reply gets the same answer and nothing is inserted twice.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pdo.agent.layout import is_policy_part
from pdo.config import ArchiveConfig, GridArchiveConfig
from pdo.records.files import atomic_write_bytes
from pdo.wire import protocol
from pdo.wire.protocol import (
    AgentSubmission,
    ArchiveStatsReply,
    EliteBatchReply,
    EliteInfo,
    EliteListing,
    EliteState,
    ErrorReply,
    SelectRequest,
    SubmitReply,
)

from .base import Archive
from .elite import Elite
from .grid import GridArchive
from .journal import Journal
from .persistence import IncrementalEncoder, load_archive
from .priority import PriorityArchive

if TYPE_CHECKING:
    from pdo.agent.schema import AgentSchema

log = logging.getLogger(__name__)
SNAPSHOT_NAME = "archive.pdoa"
JOURNAL_NAME = "archive.journal"
#: the journal of the records a background snapshot is writing; deleted once the snapshot is on disk
PREVIOUS_JOURNAL_NAME = "archive.journal.prev"
#: full states of elites lately handed out in part (to the diversifier), kept so that a diversified
#: agent can be completed from its parent even when the parent was evicted during the phase
HANDED_OUT_STATES = 64


def make_archive(config: ArchiveConfig) -> Archive:
    if isinstance(config, GridArchiveConfig):
        return GridArchive(config.dims, [tuple(r) for r in config.ranges], qd_offset=config.qd_offset)
    return PriorityArchive(config.capacity, qd_offset=config.qd_offset)


def elite_info(elite: Elite) -> EliteInfo:
    return EliteInfo(
        id=elite.id, fitness=elite.fitness, descriptor=None if elite.descriptor is None else list(elite.descriptor),
        origin=elite.origin, learner=elite.learner, step=elite.step, time=elite.time, cell=elite.cell,
    )


def _add_record(archive: Archive, record: dict) -> bool:
    return archive.add(
        {"state": record["state"]}, record["fitness"],
        record["descriptor"], elite_id=record["id"], origin=record["origin"], learner=record["learner"],
        step=int(record["step"]), time=record["time"],
    )


#: how many rejected request ids the archive remembers for idempotent replies (about 100 bytes each)
REJECTED_REMEMBERED = 100_000


class ArchiveBook:
    def __init__(self, config: ArchiveConfig, directory: str | Path, seed: int = 0,
                 schema: AgentSchema | None = None) -> None:
        """``schema``: the run's agent layout; a submission that does not fit is refused (None: any)."""
        self.config, self.schema = config, schema
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.rng = np.random.default_rng(seed)
        # request ids answered "not inserted", so that a retry gets the same answer: the newest
        # REJECTED_REMEMBERED of them (a retry comes within seconds; the set must not grow for ever)
        self._rejected: OrderedDict[str, None] = OrderedDict()
        self._handed_out: OrderedDict[str, dict[str, np.ndarray]] = OrderedDict()
        self.journal: Journal | None = None
        self._encoder = IncrementalEncoder()  # the snapshot writer's: each elite encoded once
        self.snapshot_failed = False
        self._load_durable()

    @property
    def num_submissions(self) -> int:
        """Valid submissions so far, inserted or not: the archive's own counter, which the snapshot
        keeps (and the journal's replay restores up to its insertions), so a restart does not reset it."""
        return self.archive.stats().num_adds

    def _load_durable(self) -> None:
        """The archive as the disk holds it: the snapshot, then the journal's records. At the start,
        and again after a commit failed (a full disk), so that nothing in memory was never made durable."""
        if self.journal is not None:
            with contextlib.suppress(OSError):
                self.journal.close()
        snapshot = self.directory / SNAPSHOT_NAME
        try:
            self.archive = load_archive(snapshot) if snapshot.exists() else make_archive(self.config)
        except ValueError:
            # starting empty would overwrite the elites at the next snapshot: refuse, keep the file
            # (and the journal, not yet touched) as they are for a person to look at
            log.error("archive: refusing to start, %s cannot be loaded; it is kept as it is (restore a good "
                      "copy, or move it away to start empty)", snapshot)
            raise
        # recovery cuts a torn tail and sets damaged records aside before anything is appended, so
        # that no acknowledged record lands behind bytes the reader cannot pass; a previous journal
        # is one whose background snapshot never reached the disk
        previous = self.directory / PREVIOUS_JOURNAL_NAME
        records = [*(Journal.recover(previous).records if previous.exists() else []),
                   *Journal.recover(self.directory / JOURNAL_NAME).records]
        replayed = 0
        for record in records:
            try:
                self._check_bounds(record)
            except ValueError as exc:  # journaled by an older build without the run's bounds
                log.error("archive: journaled elite %s not replayed: %s", record.get("id"), exc)
                continue
            replayed += self._insert(record)
        if replayed:
            log.info("replayed %d journaled elites", replayed)
        self.journal = Journal(self.directory / JOURNAL_NAME)
        self.dirty = replayed > 0
        if previous.exists():  # everything replayed is in memory: one durable file again, then one journal
            try:
                self.snapshot()
            except OSError as exc:  # a full disk: the set-aside journal stays, the next snapshot is a full one
                log.error("archive: %s cannot be folded into a snapshot yet (%s); it stays and is replayed",
                          PREVIOUS_JOURNAL_NAME, exc)
                self.dirty = True

    @staticmethod
    def read(config: ArchiveConfig, directory: str | Path) -> Archive:
        """The archive a directory holds (snapshot plus journal), read only: nothing is written."""
        directory = Path(directory)
        snapshot = directory / SNAPSHOT_NAME
        archive = load_archive(snapshot) if snapshot.exists() else make_archive(config)
        for name in (PREVIOUS_JOURNAL_NAME, JOURNAL_NAME):
            for record in Journal.read(directory / name):
                if record["id"] not in archive:
                    _add_record(archive, record)
        return archive

    def _check_bounds(self, record: dict) -> None:
        """The run's bounds (ArchiveConfig.fitness_bounds, descriptor_bound); ValueError with the reason."""
        low, high = self.config.fitness_bounds
        if not low <= record["fitness"] <= high:
            raise ValueError(f"fitness {record['fitness']!r} is outside the run's bounds [{low}, {high}]")
        bound = self.config.descriptor_bound
        if record["descriptor"] is not None and any(abs(v) > bound for v in record["descriptor"]):
            raise ValueError(f"a descriptor value is outside the run's bound +-{bound}")

    def _insert(self, record: dict) -> bool:
        if record["id"] in self.archive:
            return False
        return _add_record(self.archive, record)

    # ------------------------------------------------------------------ requests

    def submit(self, submission: AgentSubmission) -> SubmitReply | ErrorReply:
        return self.submit_many([submission])[0]

    def submit_many(self, submissions: list[AgentSubmission]) -> list[SubmitReply | ErrorReply]:
        """Insert in memory, journal, one fsync for the whole batch (group commit), then the
        replies: a crash before the fsync leaves the batch unacknowledged, and the senders retry
        it after the restart. If the journal cannot be written (a full disk), none of the batch is
        acknowledged and the archive goes back to what the disk holds; queries are served as before."""
        known = {s.request_id for s in submissions if s.request_id in self._rejected}
        try:
            return self._commit(submissions)
        except OSError as exc:
            log.error("archive: %d submission(s) not stored, the journal cannot be written (%s); the archive "
                      "reloads what the disk holds and keeps serving", len(submissions), exc)
            for submission in submissions:  # none of the batch was answered: forget its rejections
                if submission.request_id not in known:
                    self._rejected.pop(submission.request_id, None)
            self._load_durable()
            return [ErrorReply(error=f"submission {s.request_id}: not stored: {exc}") for s in submissions]

    def _commit(self, submissions: list[AgentSubmission]) -> list[SubmitReply | ErrorReply]:
        replies, journaled = [], False
        for submission in submissions:
            key = submission.request_id
            if key in self.archive:
                cell = self.archive.get(key).cell
                replies.append(SubmitReply(request_id=key, elite_id=key, inserted=True, cell=cell))
                continue
            if key in self._rejected:
                replies.append(SubmitReply(request_id=key, elite_id=key, inserted=False))
                continue
            info = submission.info
            record = {
                "id": key, "state": {},
                "fitness": info.fitness, "descriptor": info.descriptor, "origin": info.origin, "learner": info.learner,
                "step": info.step, "time": info.time or time.time(),
            }
            try:
                self._check_bounds(record)
                if self.schema is not None:  # layout, every tensor's bound (rng.torch's 64 KiB), values' sense
                    self.schema.check_state(submission.state, part="full" if submission.parent is None else "policy")
                parent = None if submission.parent is None else self._parent_state(submission)
                inserted = self._insert(record)
            except ValueError as exc:  # this one is refused (the archive is unchanged); the batch goes on
                replies.append(ErrorReply(error=f"submission {key}: {exc}"))
                continue
            if inserted:
                # the state is attached once admitted: most submissions to a full archive are not,
                # and need no arrays. Read-only views of the message's bytes, never written; a
                # diversified agent takes the rest of its state (value net, optimisers, reward
                # statistics, counters) from its parent, so the archive always holds whole agents.
                record["state"] = (parent or {}) | protocol.numpy_dict(submission.state, copy=False)
                self.archive.get(key).agent["state"] = record["state"]
                self.journal.write(record)
                journaled = self.dirty = True
            else:
                self._rejected[key] = None
                if len(self._rejected) > REJECTED_REMEMBERED:
                    self._rejected.popitem(last=False)
            replies.append(SubmitReply(request_id=key, elite_id=key, inserted=inserted,
                                       cell=self.archive.get(key).cell if inserted else None))
        if journaled:
            self.journal.sync()
        return replies

    def _parent_state(self, submission: AgentSubmission) -> dict[str, np.ndarray]:
        """The parent's full state, checked against the partial state that replaces its policy part."""
        parent_id = submission.parent
        if parent_id in self.archive:
            parent = self.archive.get(parent_id).agent["state"]
        elif parent_id in self._handed_out:
            parent = self._handed_out[parent_id]
        else:
            raise ValueError(f"its parent elite {parent_id!r} is neither in the archive nor lately handed out")
        expected = {name for name in parent if is_policy_part(name)}
        given = set(submission.state)
        if given != expected:
            raise ValueError(f"a diversified state must hold exactly the parent's policy part ({len(expected)} "
                             f"tensors); missing {sorted(expected - given)[:3]}, extra {sorted(given - expected)[:3]}")
        for name in expected:
            tensor, own = submission.state[name], parent[name]
            if tuple(tensor.shape) != own.shape or np.dtype(tensor.dtype) != own.dtype:
                raise ValueError(f"{name}: {tensor.dtype}{tuple(tensor.shape)} does not match the parent's "
                                 f"{own.dtype}{own.shape}")
        inherited = {name: array for name, array in parent.items() if name not in expected}
        if self.schema is not None:
            # no more than the run's layout: a parent an older build let in with a 100 MiB rng.torch
            # gave that to every child, 104,862,126 bytes a record; the child whole is then checked
            inherited = self.schema.held(inherited)
            self.schema.check_state({**inherited, **submission.state})
        return inherited

    def stats(self) -> ArchiveStatsReply:
        s = self.archive.stats()
        return ArchiveStatsReply(
            kind=self.archive.kind, num_elites=s.num_elites, num_cells=s.num_cells_or_capacity, coverage=s.coverage,
            qd_score=s.qd_score, qd_score_raw=s.qd_score_raw, qd_offset=s.qd_offset, qd_score_min=s.qd_score_min,
            max_fitness=s.max_fitness, min_fitness=s.min_fitness, mean_fitness=s.mean_fitness,
            num_submissions=s.num_adds, num_inserted=s.num_inserted, time=time.time(),
        )

    def listing(self) -> EliteListing:
        dims = list(self.config.dims) if isinstance(self.config, GridArchiveConfig) else None
        return EliteListing(kind=self.archive.kind, dims=dims, elites=[elite_info(e) for e in self.archive])

    def _state(self, elite: Elite, parts: str = "full") -> EliteState:
        state = elite.agent["state"]
        if parts == "policy":
            self._handed_out[elite.id] = state
            self._handed_out.move_to_end(elite.id)
            while len(self._handed_out) > HANDED_OUT_STATES:
                self._handed_out.popitem(last=False)
            state = {name: array for name, array in state.items() if is_policy_part(name)}
        elif parts == "info":
            state = {}
        return EliteState(info=elite_info(elite), state=protocol.tensor_dict(state))

    def elite(self, elite_id: str) -> EliteBatchReply:
        return EliteBatchReply(elites=[self._state(self.archive.get(elite_id))])

    def select(self, request: SelectRequest) -> EliteBatchReply:
        if len(self.archive) == 0:
            return EliteBatchReply(elites=[])
        rng = np.random.default_rng(request.seed) if request.seed is not None else self.rng
        if request.mode == "top":
            chosen = self.archive.top(request.k)
        elif request.mode == "sample":
            chosen = self.archive.sample(request.k, rng)
        else:  # the fittest of each of `clusters` k-means clusters; k of them, drawn uniformly
            chosen = self.archive.select_clustered(request.clusters or request.k, rng)
            if len(chosen) > request.k:
                chosen = [chosen[i] for i in sorted(rng.choice(len(chosen), size=request.k, replace=False))]
        return EliteBatchReply(elites=[self._state(e, request.parts) for e in chosen])

    # ------------------------------------------------------------------ persistence

    def snapshot(self) -> Path:
        """Atomic snapshot of the whole archive, then the journal(s) it makes redundant are emptied.
        On the calling thread: at the start, at the end, and after a background snapshot failed."""
        path = self.directory / SNAPSHOT_NAME
        self.archive.save(path)
        self.journal.truncate()
        (self.directory / PREVIOUS_JOURNAL_NAME).unlink(missing_ok=True)
        self.dirty = False
        return path

    def begin_snapshot(self) -> tuple | None:
        """The serving thread's part of a snapshot that does not hold it up: a shallow copy of the
        archive's contents, and the journal moved aside as the previous journal while new records go
        to a fresh one. Hand the result to :meth:`write_snapshot` on another thread. None: the last
        one did not finish, so a full snapshot was taken here instead. A crash in between loses
        nothing: the start replays the previous journal, then the current one."""
        if self.snapshot_failed or (self.directory / PREVIOUS_JOURNAL_NAME).exists():
            self.snapshot_failed = False
            self.snapshot()
            return None
        export = (self.archive.kind, *self.archive._export())
        self.journal.close()
        os.replace(self.directory / JOURNAL_NAME, self.directory / PREVIOUS_JOURNAL_NAME)
        self.journal = Journal(self.directory / JOURNAL_NAME)
        self.dirty = False
        return export

    def write_snapshot(self, export: tuple) -> None:
        """Encode (each elite once) and write what :meth:`begin_snapshot` took, then drop the previous
        journal. Never raises: on failure (a full disk) the previous journal stays and the next
        snapshot is a full one."""
        try:
            atomic_write_bytes(self.directory / SNAPSHOT_NAME, self._encoder.encode(*export))
            (self.directory / PREVIOUS_JOURNAL_NAME).unlink(missing_ok=True)
        except Exception:
            log.exception("archive: snapshot failed; its records stay in %s", PREVIOUS_JOURNAL_NAME)
            self.snapshot_failed = True

    def close(self) -> None:
        self.snapshot()
        self.journal.close()
