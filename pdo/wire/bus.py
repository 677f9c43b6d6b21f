"""The transport every role talks through: publish, subscribe, query, liveliness.

Two implementations share this interface and its semantics:

* :class:`pdo.wire.transport.ZenohBus`: a Zenoh session (the service, one process per role);
* :class:`LocalBus`: in-process, for the serial runner and for unit tests of the roles. A publish
  to no subscriber is lost; a query nobody serves, or one whose server does not answer in time,
  fails with :class:`TransportError`. Messages are encoded on the way in and decoded on the way
  out, as on the wire, so no role ever shares an object with another.

Every receiving port (inbox, latest, batched queryable) drops and counts a message whose body
names another sender than its key (:mod:`pdo.wire.identity`): the key, which the run's ACL ties to a
login, is the sender's identity.

Queries are answered on the serving role's own thread (``QueryServer.poll``), so the state behind
a handler needs no lock. On the in-process bus a query asked from the server's own thread (the
serial runner: one thread for every role) is answered at once, inline.
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from typing import Generic, Protocol, TypeVar

from pdo.wire import identity, protocol
from pdo.wire.fair_queue import FairLimits, Scheduler
from pdo.wire.protocol import ErrorReply, Message, ProtocolError

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)


class TransportError(RuntimeError):
    """A query that got no valid reply (timeout, no queryable, or an error reply)."""


class RefusedError(TransportError):
    """The receiver answered with an ErrorReply: the request itself is bad, retrying cannot help."""


class Closeable(Protocol):
    def close(self) -> None: ...


class Publisher(Protocol):
    def put(self, message: Message) -> None: ...
    def close(self) -> None: ...


class IncomingQuery(Protocol):
    """A query as a server sees it, whatever carried it."""

    key: str
    payload: bytes | None

    def reply(self, key: str, data: bytes) -> None: ...
    def finish(self) -> None: ...  # answered or refused: the asker stops waiting for more


Handler = Callable[[bytes | None, str], Message]


def decode_any(data: bytes) -> Message:
    try:
        return protocol.decode(data)
    except ProtocolError:
        return protocol.from_json(data)  # the JSON form (stats, listings, errors)


def first_valid(key: str, replies: Iterable[tuple[bytes | None, bytes | None]], expected: type[M],
                timeout: float) -> M:
    """The first reply (``(ok, err)`` payloads) that decodes as ``expected``; TransportError otherwise."""
    problems = []
    for ok, err in replies:
        if ok is None:
            problems.append((err or b"")[:200].decode(errors="replace"))
            continue
        try:
            decoded = decode_any(ok)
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


def first_json(key: str, replies: Iterable[tuple[bytes | None, bytes | None]], timeout: float) -> dict:
    for ok, _ in replies:
        if ok is not None:
            return json.loads(ok)
    raise TransportError(f"{key}: no reply within {timeout} s")


class QueryServer:
    """Queryables answered from the owner's thread: ``poll()`` waits for and answers queries.

    Transport callbacks only enqueue the query (they never block); the owner's thread answers
    everything. A handler that raises ValueError (bad input) answers with an ErrorReply and
    changes nothing; any other exception is logged and answered as an internal error, so one
    message never ends a serving loop. Batched queryables hand all their queued queries to one
    call (the archive commits a whole batch with one fsync).

    Fair to every asker (``limits``, pdo/wire/fair_queue.py; issue 29: one learner's flood of selects
    held every submission): each poll answers the batched queries first, then single queries in
    turn per asker (the sender its key names) under a per-poll budget; a single query beyond its
    asker's bound is refused at once ("busy", counted in ``busy``), and one older than
    ``max_age_s`` is finished uncomputed (its asker has given up; counted in ``expired``).
    """

    def __init__(self, declare: Callable[[str, Callable[[IncomingQuery], None]], Closeable],
                 limits: FairLimits | None = None) -> None:
        self._declare_on = declare
        self.owner = threading.get_ident()
        self.limits = limits or FairLimits()
        self._ready = threading.Condition()  # guards _queue: transport threads offer, the owner takes
        self._queue: Scheduler[tuple[int, IncomingQuery]] = Scheduler(self.limits)
        self._queryables: list[Closeable] = []
        self._entries: list[tuple[str, Handler, bool]] = []
        self._batched: list[tuple[Callable, Callable]] = []
        self.misattributed = 0  # requests whose body named another sender than their key (pdo/wire/identity.py)
        self.busy = 0  # single queries refused at once: their asker had limits.per_asker queued
        self.expired = 0  # single queries finished uncomputed: older than limits.max_age_s

    def add(self, key: str, handler: Handler, json_replies: bool = False) -> None:
        index = len(self._entries)
        self._entries.append((key, handler, json_replies))
        self._queryables.append(self._declare_on(key, lambda q: self._offer(index, q)))

    def add_now(self, key: str, current: Callable[[], bytes]) -> None:
        """A queryable answered at once on the transport's thread with ``current()``: bytes the role
        keeps up to date (a reference swap, no lock), so the answer never waits behind other work."""
        def answer(query: IncomingQuery) -> None:
            try:
                query.reply(key, current())
            finally:
                query.finish()

        self._queryables.append(self._declare_on(key, answer))

    def add_batched(self, key: str, decode: Callable[[bytes | None], Message],
                    handle: Callable[[list[Message]], list[Message]]) -> None:
        index = len(self._batched)
        self._batched.append((decode, handle))
        self._queryables.append(self._declare_on(key, lambda q: self._offer_batch(index, q)))

    def _offer(self, index: int, query: IncomingQuery) -> None:
        """On the transport's thread: queue a single query, or refuse it at once when its asker is at its bound."""
        asker = identity.asker_of_key(query.key, self.limits.max_population)
        with self._ready:
            queued = self._queue.offer(asker, (index, query), time.monotonic())
            if queued:
                self._ready.notify()
            else:
                self.busy += 1
        if not queued:
            key, _, json_replies = self._entries[index]
            self._reply(query, key, ErrorReply(error=f"busy: {asker or 'anonymous'} already has "
                                                     f"{self.limits.per_asker} queries queued; ask again later"),
                        json_replies)

    def _offer_batch(self, index: int, query: IncomingQuery) -> None:
        with self._ready:
            self._queue.offer_batch((index, query))
            self._ready.notify()

    def poll(self, timeout: float = 0.0) -> int:
        """Answer the queued batched queries, then single queries under the poll's budget, waiting up to
        ``timeout`` seconds for the first query; the number of queries answered or dropped."""
        with self._ready:
            if timeout > 0 and not self._queue.pending():
                self._ready.wait(timeout)
            batch = self._queue.take_batch()
        batches: dict[int, list[IncomingQuery]] = {}
        for index, query in batch:
            batches.setdefault(index, []).append(query)
        for index, queries in batches.items():
            self._answer_batch(queries, *self._batched[index])
        handled, answered, started = len(batch), 0, time.monotonic()
        while True:
            with self._ready:
                single, expired = self._queue.take_single(time.monotonic(), answered, started)
            for _, query in expired:  # its asker's timeout has passed: nobody waits for the answer
                self.expired += 1
                query.finish()
            handled += len(expired)
            if single is None:
                return handled
            index, query = single
            self._answer(query, *self._entries[index])
            answered += 1
            handled += 1

    def _attributed(self, request: Message | None, key: str) -> Message | None:
        """``request`` if its body names the sender its key names; ValueError (refused) otherwise."""
        problem = None if request is None else identity.disagreement(key, request)
        if problem is not None:
            self.misattributed += 1
            log.warning("refused a request: %s", problem)
            raise ValueError(problem)
        return request

    def _answer_batch(self, queries: list[IncomingQuery], decode: Callable, handle: Callable) -> None:
        accepted, requests, refused = [], [], []
        for query in queries:
            try:
                requests.append(self._attributed(decode(query.payload), query.key))
                accepted.append(query)
            except (ValueError, ProtocolError) as exc:
                refused.append((query, ErrorReply(error=str(exc) or type(exc).__name__)))
        try:
            replies = handle(requests) if requests else []
        except Exception as exc:  # a bug must not kill the service
            log.exception("batched handler failed")
            replies = [ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")] * len(accepted)
        for query, reply in [*zip(accepted, replies, strict=True), *refused]:
            try:
                query.reply(query.key, protocol.encode(reply))
            finally:
                query.finish()

    @classmethod
    def _answer(cls, query: IncomingQuery, key: str, handler: Handler, json_replies: bool) -> None:
        try:
            reply = handler(query.payload, query.key)
        except (ValueError, KeyError, ProtocolError) as exc:
            reply = ErrorReply(error=str(exc) or type(exc).__name__)
        except Exception as exc:  # a bug must not kill the service
            log.exception("handler for %s failed", query.key)
            reply = ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")
        except BaseException:
            query.finish()  # interrupted: the asker stops waiting
            raise
        cls._reply(query, key, reply, json_replies)

    @staticmethod
    def _reply(query: IncomingQuery, key: str, reply: Message, json_replies: bool) -> None:
        try:
            data = protocol.to_json(reply).encode() if json_replies and reply.JSON else protocol.encode(reply)
            # a wildcard queryable (archive/elite/*) answers on the concrete key it was asked
            query.reply(query.key if "*" in key else key, data)
        finally:
            query.finish()

    def close(self) -> None:
        for queryable in self._queryables:
            queryable.close()
        self._queryables.clear()
        with self._ready:  # finish (and so answer "no reply" to) whatever is still queued
            left = self._queue.drain()
        for _, query in left:
            query.finish()


def _misattributed(key: str, message: Message) -> bool:
    """Whether ``message`` names another sender than ``key`` does (logged; the caller drops it)."""
    problem = identity.disagreement(key, message)
    if problem is not None:
        log.warning("dropped a message: %s", problem)
    return problem is not None


class Latest(Generic[M]):
    """The newest decoded message per concrete key of a subscription (a ring of one per key).

    A message whose body names another sender than its key is dropped and counted in
    ``misattributed`` (pdo/wire/identity.py): it neither replaces the key's message nor refreshes its age."""

    def __init__(self, expected: type[M]) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, M] = {}
        self._received: dict[str, float] = {}  # monotonic time of each key's newest message
        self._expected = expected
        self._close: Callable[[], None] = lambda: None
        self.misattributed = 0

    def offer(self, key: str, data: bytes) -> None:
        try:
            message = protocol.decode(data, self._expected)
        except ProtocolError:
            log.warning("dropped a malformed %s on %s", self._expected.TYPE, key)
            return
        if _misattributed(key, message):
            self.misattributed += 1
            return
        with self._lock:
            self._values[key] = message
            self._received[key] = time.monotonic()

    def snapshot(self) -> dict[str, M]:
        with self._lock:
            return dict(self._values)

    def ages(self) -> dict[str, float]:
        """Seconds since each key's newest message arrived (here: no clock of the sender's is trusted)."""
        now = time.monotonic()
        with self._lock:
            return {key: now - when for key, when in self._received.items()}

    def close(self) -> None:
        self._close()


class Inbox(Generic[M]):
    """A FIFO of one message type from a subscription; ``drain()`` returns what arrived, decoded.
    A message whose body names another sender than its key is dropped and counted in ``misattributed``."""

    def __init__(self, expected: type[M], receive: Callable[[], tuple[str, bytes] | None],
                 close: Callable[[], None]) -> None:
        self._expected, self._receive, self._close = expected, receive, close
        self.misattributed = 0

    def drain(self) -> list[M]:
        messages = []
        while (item := self._receive()) is not None:
            key, data = item
            try:
                message = protocol.decode(data, self._expected)
            except ProtocolError as exc:
                log.warning("dropped a malformed %s on %s: %s", self._expected.TYPE, key, exc)
                continue
            if _misattributed(key, message):
                self.misattributed += 1
                continue
            messages.append(message)
        return messages

    def close(self) -> None:
        self._close()


class Bus(ABC):
    """What a role may do with the transport. Keys come from :mod:`pdo.wire.keys`; wiring from
    :mod:`pdo.wire.wiring`."""

    @abstractmethod
    def publisher(self, key: str) -> Publisher: ...

    @abstractmethod
    def inbox(self, key: str, expected: type[M], capacity: int = 64) -> Inbox[M]: ...

    @abstractmethod
    def latest(self, key: str, expected: type[M]) -> Latest[M]: ...

    @abstractmethod
    def query_server(self, limits: FairLimits | None = None) -> QueryServer: ...

    @abstractmethod
    def request(self, key: str, message: Message | None, expected: type[M], timeout: float = 10.0) -> M:
        """Send one query, return the first valid reply as ``expected``; TransportError otherwise."""

    @abstractmethod
    def request_json(self, key: str, timeout: float = 5.0) -> dict:
        """A query answered in JSON (stats, elites, status)."""

    @abstractmethod
    def token(self, key: str) -> Closeable:
        """A liveliness token: present until closed or until this process dies."""

    @abstractmethod
    def watch(self, key: str, on_change: Callable[[str, bool], None]) -> Closeable:
        """Calls ``on_change(token_key, alive)`` for every token matching ``key``, present ones first."""

    @abstractmethod
    def close(self) -> None: ...


# ---------------------------------------------------------------------------- key expressions


def intersects(a: str, b: str) -> bool:
    """Whether two key expressions (``*``: one chunk, ``**``: any number of chunks) share a key."""

    def match(x: list[str], y: list[str]) -> bool:
        if not x or not y:
            return all(c == "**" for c in x) and all(c == "**" for c in y)
        if x[0] == "**":
            return match(x[1:], y) or match(x, y[1:])
        if y[0] == "**":
            return match(x, y[1:]) or match(x[1:], y)
        return (x[0] == y[0] or "*" in (x[0], y[0])) and match(x[1:], y[1:])

    return match(a.split("/"), b.split("/"))


# ---------------------------------------------------------------------------- in-process


class _Handle:
    def __init__(self, close: Callable[[], None]) -> None:
        self._close, self._closed = close, False

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()


class _LocalQuery:
    def __init__(self, key: str, payload: bytes | None) -> None:
        self.key, self.payload = key, payload
        self.replies: list[tuple[bytes | None, bytes | None]] = []
        self.done = threading.Event()

    def reply(self, key: str, data: bytes) -> None:
        self.replies.append((data, None))

    def finish(self) -> None:
        self.done.set()


class _LocalPublisher:
    def __init__(self, bus: LocalBus, key: str) -> None:
        self._bus, self._key = bus, key

    def put(self, message: Message) -> None:
        self._bus._deliver(self._key, protocol.encode(message))

    def close(self) -> None:
        pass


class LocalBus(Bus):
    """The in-process bus: same semantics as Zenoh, no sockets, no threads of its own.

    An inbox holds at most ``capacity`` messages and drops the oldest when full, as the Zenoh
    bus's ring channels do (a flood must never block whoever delivers)."""

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._subscribers: dict[int, tuple[str, Callable[[str, bytes], None]]] = {}
        self._queryables: dict[int, tuple[str, Callable[[IncomingQuery], None], QueryServer]] = {}
        self._tokens: collections.Counter[str] = collections.Counter()
        self._watchers: dict[int, tuple[str, Callable[[str, bool], None]]] = {}
        self._ids = iter(range(1 << 62))
        self.dropped = 0  # messages an inbox dropped because it was full

    def _register(self, table: dict, entry: tuple) -> _Handle:
        with self._lock:
            ident = next(self._ids)
            table[ident] = entry
        return _Handle(lambda: table.pop(ident, None))

    def _deliver(self, key: str, data: bytes) -> None:
        with self._lock:
            targets = [push for pattern, push in self._subscribers.values() if intersects(pattern, key)]
        for push in targets:
            push(key, data)

    def publisher(self, key: str) -> Publisher:
        return _LocalPublisher(self, key)

    def inbox(self, key: str, expected: type[M], capacity: int = 64) -> Inbox[M]:
        buffer: collections.deque[tuple[str, bytes]] = collections.deque()

        def push(concrete: str, data: bytes) -> None:
            if len(buffer) >= capacity:
                buffer.popleft()
                self.dropped += 1
            buffer.append((concrete, data))

        handle = self._register(self._subscribers, (key, push))
        return Inbox(expected, lambda: buffer.popleft() if buffer else None, handle.close)

    def latest(self, key: str, expected: type[M]) -> Latest[M]:
        latest = Latest(expected)
        latest._close = self._register(self._subscribers, (key, latest.offer)).close
        return latest

    def query_server(self, limits: FairLimits | None = None) -> QueryServer:
        server: QueryServer

        def declare(key: str, callback: Callable[[IncomingQuery], None]) -> Closeable:
            return self._register(self._queryables, (key, callback, server))

        server = QueryServer(declare, limits)
        return server

    def _ask(self, key: str, payload: bytes | None, timeout: float) -> list[tuple[bytes | None, bytes | None]]:
        with self._lock:
            targets = [(callback, server) for pattern, callback, server in self._queryables.values()
                       if intersects(pattern, key)]
        queries = []
        for callback, server in targets:
            query = _LocalQuery(key, payload)
            callback(query)
            # the serving role runs on this thread: it answers now (a poll answers a share of the queue)
            while server.owner == threading.get_ident() and not query.done.is_set() and server.poll():
                pass
            queries.append(query)
        for query in queries:
            query.done.wait(timeout)
        return [reply for query in queries for reply in query.replies]

    def request(self, key: str, message: Message | None, expected: type[M], timeout: float = 10.0) -> M:
        payload = protocol.encode(message) if message is not None else None
        return first_valid(key, self._ask(key, payload, timeout), expected, timeout)

    def request_json(self, key: str, timeout: float = 5.0) -> dict:
        return first_json(key, self._ask(key, None, timeout), timeout)

    def token(self, key: str) -> Closeable:
        with self._lock:
            self._tokens[key] += 1
            watchers = [w for pattern, w in self._watchers.values() if intersects(pattern, key)]
        for on_change in watchers:
            on_change(key, True)

        def undeclare() -> None:
            with self._lock:
                self._tokens[key] -= 1
                gone = self._tokens[key] == 0
                watchers = [w for pattern, w in self._watchers.values() if intersects(pattern, key)]
            if gone:
                for on_change in watchers:
                    on_change(key, False)

        return _Handle(undeclare)

    def watch(self, key: str, on_change: Callable[[str, bool], None]) -> Closeable:
        handle = self._register(self._watchers, (key, on_change))
        with self._lock:
            present = [k for k, n in self._tokens.items() if n > 0 and intersects(key, k)]
        for token in present:
            on_change(token, True)
        return handle

    def close(self) -> None:
        with self._lock:
            self._subscribers.clear()
            self._queryables.clear()
            self._watchers.clear()
