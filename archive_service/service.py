"""The archive role: an ArchiveBook behind its ports (see pdo/wiring.py and docs/protocol.md)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from pdo.bus import Bus
from pdo.config import RunConfig
from pdo.keys import RunKeys
from pdo.learner.schema import AgentSchema
from pdo.run_lock import RunLock
from pdo.wiring import connect

from .book import ArchiveBook

log = logging.getLogger(__name__)


class ArchiveService:
    """Answers the archive's queries, publishes its stats each second, snapshots when due.

    ``poll`` is one turn of the serving loop; the process runs it until told to stop, the
    serial runner calls it between the other roles' steps (and the in-process bus answers a
    query asked on the same thread at once)."""

    def __init__(self, config: RunConfig, run_dir: Path, bus: Bus, lock_wait_s: float = 30.0) -> None:
        self.config, self.run_dir = config, run_dir
        # one archive per run: a quick restart waits for the old archive to drain and let go
        self.lock = RunLock(run_dir / "archive" / ".lock", "archive", wait_s=lock_wait_s)
        try:
            self.book = ArchiveBook(config.archive, run_dir / "archive", seed=config.seed_for("archive"),
                                    schema=AgentSchema.for_run(config))
        except BaseException:
            self.lock.release()
            raise
        book = self.book
        self.ports = connect(bus, "archive", RunKeys(config.run_id), handlers={
            "submit": book.submit_many,
            "stats": lambda _request, _key: book.stats(),
            "elites": lambda _request, _key: book.listing(),
            "elite": lambda _request, key: book.elite(key.rsplit("/", 1)[1]),
            "select": lambda request, _key: book.select(request),
        })
        self._last_snapshot = self._last_stats = time.monotonic()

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
                self.book.snapshot_in_background()  # queries go on being answered meanwhile
            except Exception:
                log.exception("archive: snapshot failed; the journal still holds every acknowledged elite")
        if now - self._last_stats >= 1.0:
            self._last_stats = now
            try:
                self.ports.stats_out.put(self.book.stats())
            except Exception:
                log.exception("archive: the stats could not be published")
        return True

    def close(self) -> None:
        """Answer what is already queued, snapshot, and leave."""
        self.ports.server.poll()
        try:
            self.book.close()
        finally:
            self.ports.close()
            self.lock.release()
        log.info("archive service stopped; snapshot in %s", self.run_dir / "archive")


def serve_archive(config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event) -> None:
    """Serve until ``stop`` is set (SIGTERM/SIGINT) or the coordinator says stop; snapshot on the way out."""
    service = ArchiveService(config, run_dir, bus)
    try:
        while not stop.is_set() and service.poll(timeout=0.05):
            pass
    finally:
        service.close()
