"""The archive service process: an ArchiveBook behind Zenoh queryables (see docs/protocol.md)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import zenoh

from pdo import protocol
from pdo.config import RunConfig
from pdo.keys import RunKeys
from pdo.protocol import AgentSubmission, Command, SelectRequest
from pdo.transport import QueryServer, publish, publisher

from .book import ArchiveBook

log = logging.getLogger(__name__)


def _stop_requested(commands) -> bool:
    while (sample := commands.try_recv()) is not None:
        try:
            if protocol.decode(sample.payload.to_bytes(), Command).action == "stop":
                return True
        except protocol.ProtocolError:
            continue
    return False


def serve_archive(config: RunConfig, run_dir: Path, session: zenoh.Session, stop: threading.Event) -> None:
    """Serve until ``stop`` is set (SIGTERM/SIGINT) or the coordinator says stop; snapshot on the way out."""
    keys = RunKeys(config.run_id)
    book = ArchiveBook(config.archive, run_dir / "archive", seed=config.seed_for("archive"))
    server = QueryServer(session)
    server.add_batched(keys.archive_submit, lambda payload: protocol.decode(payload, AgentSubmission), book.submit_many)
    server.add(keys.archive_stats, lambda payload, _: book.stats(), json_replies=True)
    server.add(keys.archive_elites, lambda payload, _: book.listing(), json_replies=True)
    server.add(f"{keys.prefix}/archive/elite/*", lambda payload, key: book.elite(key.rsplit("/", 1)[1]))
    server.add(keys.archive_select, lambda payload, _: book.select(protocol.decode(payload, SelectRequest)))
    stats_out = publisher(session, keys.archive_stats)
    commands = session.declare_subscriber(keys.archive_command, zenoh.handlers.FifoChannel(16))
    last_snapshot = last_stats = time.monotonic()
    try:
        while not stop.is_set():
            server.poll(timeout=0.05)
            if _stop_requested(commands):
                break
            now = time.monotonic()
            if book.dirty and now - last_snapshot >= config.logging.snapshot_interval_s:
                book.snapshot()
                last_snapshot = now
            if now - last_stats >= 1.0:
                publish(stats_out, book.stats())
                last_stats = now
        server.poll()  # answer what is already queued before shutting down
    finally:
        book.close()
        commands.undeclare()
        server.close()
        stats_out.undeclare()
        log.info("archive service stopped; snapshot in %s", run_dir / "archive")
