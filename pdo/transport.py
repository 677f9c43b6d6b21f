"""Thin Zenoh plumbing shared by every process: sessions, typed queries, queryables, publishers.

All payloads are :mod:`pdo.protocol` messages (msgpack) or their JSON form; nothing else goes on
the wire. Facts (zenoh-python 1.10): a session in ``mode: router`` routes between clients, so
no zenohd is needed; multicast scouting is off and endpoints are explicit; large payloads go
with ``CongestionControl.BLOCK``; a ``Query`` must be dropped (``with query:``) or the caller
waits for its timeout; every session must be closed or interpreter exit can hang.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
from collections.abc import Callable
from typing import TypeVar

import zenoh

from . import protocol
from .config import ZenohConfig
from .protocol import ErrorReply, Message, ProtocolError

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)


class TransportError(RuntimeError):
    """A query that got no valid reply (timeout, no queryable, or an error reply)."""


class RefusedError(TransportError):
    """The receiver answered with an ErrorReply: the request itself is bad, retrying cannot help."""


def session_config(mode: str, zconfig: ZenohConfig, listen: list[str] | None = None,
                   connect: list[str] | None = None) -> zenoh.Config:
    config = zenoh.Config.from_file(str(zconfig.config_file)) if zconfig.config_file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(zconfig.multicast_scouting))
    config.insert_json5("transport/link/tx/lease", json.dumps(zconfig.lease_ms))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def open_router(zconfig: ZenohConfig) -> zenoh.Session:
    """The coordinator's session: it *is* the router other processes connect to."""
    return zenoh.open(session_config("router", zconfig, listen=zconfig.listen))


def open_client(zconfig: ZenohConfig, connect: list[str] | None = None) -> zenoh.Session:
    """A worker's session: a client of the router(s) in ``connect`` (default: the listen endpoints)."""
    return zenoh.open(session_config("client", zconfig, connect=connect or zconfig.connect or zconfig.listen))


def _decode_any(data: bytes) -> Message:
    try:
        return protocol.decode(data)
    except ProtocolError:
        return protocol.from_json(data)  # the JSON form (stats, listings, errors)


def request(session: zenoh.Session, key: str, message: Message | None, expected: type[M],
            timeout: float = 10.0) -> M:
    """Send one query, return the first valid reply as ``expected``; raise TransportError otherwise."""
    payload = protocol.encode(message) if message is not None else None
    problems = []
    for reply in session.get(key, payload=payload, timeout=timeout):
        if reply.ok is None:
            problems.append(reply.err.payload.to_bytes()[:200].decode(errors="replace"))
            continue
        try:
            decoded = _decode_any(reply.ok.payload.to_bytes())
        except ProtocolError as exc:
            problems.append(str(exc))
            continue
        if isinstance(decoded, expected):
            return decoded
        if isinstance(decoded, ErrorReply):
            raise RefusedError(f"{key}: {decoded.error}")
        problems.append(f"unexpected {decoded.TYPE} reply")
    detail = f" ({'; '.join(problems)})" if problems else ""
    raise TransportError(f"{key}: no valid reply within {timeout} s{detail}")


def request_json(session: zenoh.Session, key: str, timeout: float = 5.0) -> dict:
    """A query answered in JSON (stats, elites, status): the decoded object, for any client."""
    for reply in session.get(key, timeout=timeout):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    raise TransportError(f"{key}: no reply within {timeout} s")


Handler = Callable[[bytes | None, str], Message]


class QueryServer:
    """Queryables answered from the owner's thread: ``poll()`` waits for and answers queries.

    Zenoh's callbacks only enqueue the query (they never block or call Zenoh); the owner's
    thread answers everything, so the state behind the handlers needs no lock and a slow fsync
    never stalls Zenoh. A handler that raises ValueError (bad input) answers with an
    ErrorReply and changes nothing. Batched queryables hand all their queued queries to one
    call (the archive commits a whole batch with one fsync).
    """

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._queryables: list = []
        self._entries: list[tuple[str, Handler, bool]] = []
        self._batched: list[tuple[Callable, Callable]] = []

    def _declare(self, key: str, tag: tuple[str, int]) -> None:
        self._queryables.append(self._session.declare_queryable(key, lambda q: self._queue.put((tag, q))))

    def add(self, key: str, handler: Handler, json_replies: bool = False) -> None:
        self._declare(key, ("single", len(self._entries)))
        self._entries.append((key, handler, json_replies))

    def add_batched(self, key: str, decode: Callable[[bytes | None], Message],
                    handle: Callable[[list[Message]], list[Message]]) -> None:
        self._declare(key, ("batch", len(self._batched)))
        self._batched.append((decode, handle))

    def poll(self, timeout: float = 0.0) -> int:
        """Answer every queued query, waiting up to ``timeout`` seconds for the first one."""
        try:
            first = self._queue.get(timeout=timeout) if timeout > 0 else self._queue.get_nowait()
        except queue.Empty:
            return 0
        pending = [first]
        while True:
            try:
                pending.append(self._queue.get_nowait())
            except queue.Empty:
                break
        batches: dict[int, list] = {}
        for (kind, index), query in pending:
            if kind == "single":
                self._answer(query, *self._entries[index])
            else:
                batches.setdefault(index, []).append(query)
        for index, queries in batches.items():
            self._answer_batch(queries, *self._batched[index])
        return len(pending)

    @staticmethod
    def _answer_batch(queries: list, decode: Callable, handle: Callable) -> None:
        accepted, requests, refused = [], [], []
        for query in queries:
            try:
                requests.append(decode(query.payload.to_bytes() if query.payload is not None else None))
                accepted.append(query)
            except (ValueError, ProtocolError) as exc:
                refused.append((query, ErrorReply(error=str(exc) or type(exc).__name__)))
        replies = handle(requests) if requests else []
        for query, reply in [*zip(accepted, replies, strict=True), *refused]:
            with query:
                query.reply(query.key_expr, protocol.encode(reply))

    @staticmethod
    def _answer(query: zenoh.Query, key: str, handler: Handler, json_replies: bool) -> None:
        with query:
            payload = query.payload.to_bytes() if query.payload is not None else None
            try:
                reply = handler(payload, str(query.key_expr))
            except (ValueError, KeyError, ProtocolError) as exc:
                reply = ErrorReply(error=str(exc) or type(exc).__name__)
            except Exception as exc:  # a bug must not kill the service
                log.exception("handler for %s failed", query.key_expr)
                reply = ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")
            data = protocol.to_json(reply).encode() if json_replies and reply.JSON else protocol.encode(reply)
            # a wildcard query (pdo/*/coordinator/status) is answered on the concrete key it matched
            query.reply(query.key_expr if "*" in key else key, data)

    def close(self) -> None:
        for queryable in self._queryables:
            queryable.undeclare()
        self._queryables.clear()
        while True:  # drop (and so answer "no reply" to) whatever is still queued
            try:
                _, query = self._queue.get_nowait()
            except queue.Empty:
                break
            query.drop()


class Latest:
    """Keeps the newest decoded message per key from a subscription (a ring of one per key)."""

    def __init__(self, session: zenoh.Session, key: str, expected: type[M]) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, M] = {}
        self._expected = expected
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            message = protocol.decode(sample.payload.to_bytes(), self._expected)
        except ProtocolError:
            log.warning("dropped a malformed %s on %s", self._expected.TYPE, sample.key_expr)
            return
        with self._lock:
            self._values[str(sample.key_expr)] = message

    def snapshot(self) -> dict[str, M]:
        with self._lock:
            return dict(self._values)

    def close(self) -> None:
        self._subscriber.undeclare()


def publisher(session: zenoh.Session, key: str):
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)


def publish(pub, message: Message) -> None:
    pub.put(protocol.encode(message))
