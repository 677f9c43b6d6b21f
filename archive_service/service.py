"""The archive role: an ArchiveBook behind its ports (see pdo/wire/wiring.py and docs/protocol.md)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from pdo.agent.schema import AgentSchema
from pdo.config import RunConfig
from pdo.records.run_dir import RunDir
from pdo.records.run_lock import RunLock
from pdo.wire import protocol
from pdo.wire.bus import Bus
from pdo.wire.fair_queue import FairLimits
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import ArchiveStatsReply
from pdo.wire.wiring import connect

from .book import ArchiveBook
from .query_budget import QueryBudget, select_cost

log = logging.getLogger(__name__)


class ArchiveService:
    """Answers the archive's queries, publishes its stats each second, snapshots when due.

    ``poll`` is one turn of the serving loop; the process runs it until told to stop, the
    serial runner calls it between the other roles' steps (and the in-process bus answers a
    query asked on the same thread at once)."""

    def __init__(self, config: RunConfig, run_dir: Path, bus: Bus, lock_wait_s: float | None = None) -> None:
        self.config, self.run_dir = config, run_dir
        # one archive per run: a quick restart waits for the old archive to drain and let go (it stops
        # zenoh.coordinator_timeout_s after its coordinator died)
        wait = (config.zenoh.coordinator_timeout_s or 0.0) + 30.0 if lock_wait_s is None else lock_wait_s
        self.lock = RunLock(RunDir(run_dir).archive_lock, "archive", wait_s=wait)
        try:
            self.book = ArchiveBook(config.archive, RunDir(run_dir).archive, seed=config.seed_for("archive"),
                                    schema=AgentSchema.for_run(config))
        except BaseException:
            self.lock.release()
            raise
        book = self.book
        self.ports = None
        queries = config.archive.queries
        self.budget = QueryBudget(queries, config.max_population)
        self._stats_json = protocol.to_json(self.stats()).encode()  # before the port that reads it exists
        # fair to every asker: submissions first, each asker's queue bounded, stale queries dropped
        limits = FairLimits(per_asker=queries.per_asker, poll_queries=queries.poll_queries,
                            poll_budget_s=queries.poll_budget_s, max_age_s=queries.max_age_s,
                            max_population=config.max_population)
        self.ports = connect(bus, "archive", RunKeys(config.run_id), limits=limits, handlers={
            "submit": self._submit,
            "stats": lambda: self._stats_json,  # answered on the transport's thread, never queued
            "elites": lambda _request, _key: book.listing(),
            "elite": self._elite,
            "elite_from": self._elite,
            "select": self._select,
        })
        self._last_snapshot = self._last_stats = time.monotonic()
        self._snapshotter: threading.Thread | None = None

    def _submit(self, submissions: list) -> list:
        """A batch, then the stats it changed, before its replies go out: a sender that asks for the
        stats after its acknowledgement sees its own submission."""
        replies = self.book.submit_many(submissions)
        try:
            self._refresh_stats()
        except Exception:
            log.exception("archive: the stats could not be computed")
        return replies

    def _select(self, request: protocol.SelectRequest, key: str) -> protocol.EliteBatchReply:
        self.budget.charge(key, select_cost(request, len(self.book.archive)))  # before any state is copied
        return self.book.select(request)

    def _elite(self, _request: None, key: str) -> protocol.EliteBatchReply:
        elite_id = key.split("/")[4]  # pdo/<run>/archive/elite/<id>[/<role>/<i>]
        if elite_id in self.book.archive:  # an evicted one costs nothing: it is refused anyway
            self.budget.charge(key, 1)
        return self.book.elite(elite_id)

    def stats(self) -> ArchiveStatsReply:
        """The book's stats, with what the transport refused: bodies that named another sender, queries
        over their asker's bound, queries whose asker had gone, and queries over their identity's budget."""
        counts = {"num_queries_over_budget": self.budget.refused}
        if self.ports is not None:
            server = self.ports.server
            counts |= {"num_misattributed": server.misattributed, "num_queries_busy": server.busy,
                       "num_queries_expired": server.expired}
        return self.book.stats().model_copy(update=counts)

    def _refresh_stats(self) -> None:
        """The stats reply as JSON bytes, swapped in whole (the transport's thread reads it)."""
        self._stats_json = protocol.to_json(self.stats()).encode()

    def poll(self, timeout: float = 0.0) -> bool:
        """Answer what is queued (waiting up to ``timeout``), then housekeeping; False once told to stop."""
        self.ports.server.poll(timeout=timeout)
        if any(command.action == "stop" for command in self.ports.commands.drain()):
            return False
        now = time.monotonic()
        # housekeeping never ends the serving loop: a failed snapshot (a full disk) is retried at the
        # next interval while the journal keeps every acknowledged elite; failed stats are skipped
        if self.book.dirty and now - self._last_snapshot >= self.config.logging.snapshot_interval_s:
            self._last_snapshot = now
            try:
                self.snapshot_in_background()
            except Exception:
                log.exception("archive: snapshot failed; the journal still holds every acknowledged elite")
        if now - self._last_stats >= 1.0:
            self._last_stats = now
            try:
                stats = self.stats()
                self._stats_json = protocol.to_json(stats).encode()  # counts the refusals that changed no elite
                self.ports.stats_out.put(stats)
            except Exception:
                log.exception("archive: the stats could not be published")
        return True

    def snapshot_in_background(self) -> bool:
        """A snapshot written by a thread of its own while queries go on being answered; False while
        the previous one is still being written."""
        if self._snapshotter is not None and self._snapshotter.is_alive():
            return False
        export = self.book.begin_snapshot()
        if export is not None:
            self._snapshotter = threading.Thread(target=self.book.write_snapshot, args=(export,),
                                                 name="archive-snapshot", daemon=True)
            self._snapshotter.start()
        return True

    def wait_for_snapshot(self) -> None:
        if self._snapshotter is not None:
            self._snapshotter.join()

    def close(self) -> None:
        """Answer what is already queued, snapshot, and leave."""
        self.ports.server.poll()
        self.wait_for_snapshot()
        try:
            self.book.close()
        finally:
            self.ports.close()
            self.lock.release()
        log.info("archive service stopped; snapshot in %s", RunDir(self.run_dir).archive)


def serve_archive(config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event) -> None:
    """Serve until ``stop`` is set (SIGTERM/SIGINT) or the coordinator says stop; snapshot on the way out."""
    service = ArchiveService(config, run_dir, bus)
    try:
        while not stop.is_set() and service.poll(timeout=0.05):
            pass
    finally:
        service.close()
