"""Zenoh under the roles' bus (:class:`ZenohBus`): sessions, typed queries, queryables, publishers.

All payloads are :mod:`pdo.wire.protocol` messages (msgpack) or their JSON form; nothing else goes on
the wire. Facts (zenoh-python 1.10): a session in ``mode: router`` routes between clients, so
no zenohd is needed; multicast scouting is off and endpoints are explicit; large payloads go
with ``CongestionControl.BLOCK``; a ``Query`` must be dropped (``with query:``) or the caller
waits for its timeout; every session must be closed or interpreter exit can hang. A run's
access control (pdo.wire.access) reaches Zenoh here: the router loads its ACL and usrpwd dictionary,
clients log in with their role's user and password.
"""

from __future__ import annotations

import json
import logging
import re
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import zenoh

from pdo.config import ZenohConfig
from pdo.wire import protocol
from pdo.wire.bus import Bus, Closeable, Inbox, Latest, Publisher, QueryServer, first_json, first_valid
from pdo.wire.bus import RefusedError as RefusedError  # re-exported: clients catch them from here
from pdo.wire.bus import TransportError as TransportError
from pdo.wire.fair_queue import FairLimits
from pdo.wire.protocol import Message

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)
Login = tuple[str, str]  # a client's usrpwd user and password


@dataclass(frozen=True)
class RouterAccess:
    """What a router enforces: an ``access_control`` section and, for per-run users, the usrpwd
    dictionary file (``user:password`` lines); without one the clients' certificates identify them.
    No ``acl``: the dictionary alone (a host's ``pdo router``: a Zenoh ACL there would also judge its
    link to the coordinator's router, which logs in as nobody, and deny it)."""

    acl: dict | None
    dictionary_file: Path | None = None


def session_config(mode: str, zconfig: ZenohConfig, listen: list[str] | None = None,
                   connect: list[str] | None = None, access: RouterAccess | None = None,
                   login: Login | None = None) -> zenoh.Config:
    config = zenoh.Config.from_file(str(zconfig.config_file)) if zconfig.config_file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(zconfig.multicast_scouting))
    config.insert_json5("transport/link/tx/lease", json.dumps(zconfig.lease_ms))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    if access is not None:
        if access.acl is not None:  # replaces any access_control of the user's file
            config.insert_json5("access_control", json.dumps(access.acl))
        if access.dictionary_file is not None:
            config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(access.dictionary_file)))
    if login is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(login[0]))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(login[1]))
    return config


def free_tcp_ports(count: int = 1, host: str = "127.0.0.1") -> list[int]:
    """``count`` distinct TCP ports on ``host`` that nothing listens on right now (all bound at once,
    so they differ). Another process may still take one before it is used: for tests, benches and
    local runs, not for a shared host."""
    sockets = [socket.socket() for _ in range(count)]
    try:
        for s in sockets:
            s.bind((host, 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


class RouterStartError(RuntimeError):
    """The router could not start (a port in use, an endpoint that cannot be bound), in one line."""


def router_start_error(endpoints: list[str], error: Exception) -> RouterStartError:
    """Zenoh's error, which names Rust source files, as one line a user can act on."""
    where = ", ".join(endpoints)
    if "Address already in use" in str(error):
        return RouterStartError(f"cannot listen on {where}: the address is in use (another run or pdo router holds "
                                "it; pick a free port with --set 'zenoh.listen=[tcp/127.0.0.1:PORT]')")
    detail = re.sub(r" at /\S+\.rs:\d+\.?", "", str(error)).strip()
    return RouterStartError(f"cannot start the router on {where}: {detail}")


def open_router(zconfig: ZenohConfig, access: RouterAccess | None = None,
                connect: list[str] | None = None, login: Login | None = None) -> zenoh.Session:
    """The coordinator's session: it *is* the router other processes connect to (enforcing ``access``).
    ``connect``: other routers to peer with (``pdo router``: one router per host), logged in there as
    ``login``. RouterStartError when it cannot listen."""
    config = session_config("router", zconfig, listen=zconfig.listen, connect=connect, access=access, login=login)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise router_start_error(list(zconfig.listen), exc) from None


def open_client(zconfig: ZenohConfig, connect: list[str] | None = None, login: Login | None = None) -> zenoh.Session:
    """A worker's session: a client of the router(s) in ``connect`` (default: the listen endpoints),
    logged in as ``login`` where the run has per-run credentials."""
    return zenoh.open(session_config("client", zconfig, connect=connect or zconfig.connect or zconfig.listen,
                                     login=login))


def _replies(session: zenoh.Session, key: str, payload: bytes | None, timeout: float):
    for reply in session.get(key, payload=payload, timeout=timeout):
        if reply.ok is None:
            yield None, reply.err.payload.to_bytes()
        else:
            yield reply.ok.payload.to_bytes(), None


def request(session: zenoh.Session, key: str, message: Message | None, expected: type[M],
            timeout: float = 10.0) -> M:
    """Send one query, return the first valid reply as ``expected``; raise TransportError otherwise."""
    payload = protocol.encode(message) if message is not None else None
    return first_valid(key, _replies(session, key, payload, timeout), expected, timeout)


def request_json(session: zenoh.Session, key: str, timeout: float = 5.0) -> dict:
    """A query answered in JSON (stats, elites, status): the decoded object, for any client."""
    return first_json(key, _replies(session, key, None, timeout), timeout)


class _ZenohQuery:
    """A zenoh.Query seen through :class:`pdo.wire.bus.IncomingQuery`."""

    def __init__(self, query: zenoh.Query) -> None:
        self._query = query
        self.key = str(query.key_expr)
        self.payload = query.payload.to_bytes() if query.payload is not None else None

    def reply(self, key: str, data: bytes) -> None:
        self._query.reply(key, data)

    def finish(self) -> None:
        self._query.drop()  # a Query must be dropped, or the asker waits for its timeout


class _Closer:
    def __init__(self, close) -> None:
        self.close = close


class _ZenohPublisher:
    def __init__(self, session: zenoh.Session, key: str) -> None:
        self._publisher = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

    def put(self, message: Message) -> None:
        self._publisher.put(protocol.encode(message))

    def close(self) -> None:
        self._publisher.undeclare()


class ZenohBus(Bus):
    """The bus over one Zenoh session (a router's or a client's); ``close()`` closes the session when owned."""

    def __init__(self, session: zenoh.Session, owns_session: bool = True) -> None:
        self.session, self._owns = session, owns_session

    def publisher(self, key: str) -> Publisher:
        return _ZenohPublisher(self.session, key)

    def inbox(self, key: str, expected: type[M], capacity: int = 64) -> Inbox[M]:
        # a ring drops the oldest when full: a flood must not block the session's receiving thread (a
        # FIFO channel blocks it, and with it every query and liveliness change of this process)
        subscriber = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))

        def receive():
            sample = subscriber.try_recv()
            return None if sample is None else (str(sample.key_expr), sample.payload.to_bytes())

        return Inbox(expected, receive, subscriber.undeclare)

    def latest(self, key: str, expected: type[M]) -> Latest[M]:
        latest = Latest(expected)
        subscriber = self.session.declare_subscriber(
            key, lambda sample: latest.offer(str(sample.key_expr), sample.payload.to_bytes()))
        latest._close = subscriber.undeclare
        return latest

    def query_server(self, limits: FairLimits | None = None) -> QueryServer:
        def declare(key: str, callback) -> Closeable:
            queryable = self.session.declare_queryable(key, lambda query: callback(_ZenohQuery(query)))
            return _Closer(queryable.undeclare)

        return QueryServer(declare, limits)

    def request(self, key: str, message: Message | None, expected: type[M], timeout: float = 10.0) -> M:
        return request(self.session, key, message, expected, timeout)

    def request_json(self, key: str, timeout: float = 5.0) -> dict:
        return request_json(self.session, key, timeout)

    def token(self, key: str) -> Closeable:
        return _Closer(self.session.liveliness().declare_token(key).undeclare)

    def watch(self, key: str, on_change) -> Closeable:
        def on_sample(sample: zenoh.Sample) -> None:  # a Zenoh thread: hand over, never block
            on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        subscriber = self.session.liveliness().declare_subscriber(key, on_sample, history=True)
        return _Closer(subscriber.undeclare)

    def close(self) -> None:
        if self._owns:
            self.session.close()
