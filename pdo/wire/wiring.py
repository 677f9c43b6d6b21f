"""The wiring of the system, in one place: which role publishes, subscribes to, serves and asks what.

Like Sample Factory's ``connect_components``: a role never declares a publisher or a queryable of
its own; it calls :func:`connect` with its role name and gets its :class:`Ports`, built on any
:class:`pdo.wire.bus.Bus` (Zenoh in the service, in-process in the serial runner and in unit tests).
``python -m pdo.wire.wiring`` prints the table (docs/architecture.md shows it).

Port kinds:
* ``publish``: the role sends ``message`` on ``key``; ``per_learner`` ports make one publisher
  per learner index on first use (the coordinator's commands);
* ``inbox``: a FIFO of ``message`` from ``key`` (commands, state samples, exploit reports);
* ``latest``: the newest ``message`` per concrete key (statuses);
* ``serve_now``: a queryable answered on the transport's thread with bytes the role keeps current
  (the archive's stats: never behind a batch of submissions);
* ``serve`` / ``serve_json`` / ``serve_batched``: a queryable answering ``message`` (the
  request; None: no payload) with ``reply``; the handler comes from the role;
* ``ask``: a query the role sends to someone else's queryable (``Ports.ask``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from pdo.wire import protocol
from pdo.wire.bus import Bus, Closeable, Inbox, Latest, Publisher, QueryServer
from pdo.wire.fair_queue import FairLimits
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import (
    AgentSubmission,
    ArchiveStatsReply,
    Command,
    DiversifierStatus,
    EliteBatchReply,
    EliteListing,
    ExploitReport,
    JoinReply,
    JoinRequest,
    LearnerStatus,
    LockstepGrads,
    LockstepObs,
    LockstepOutputs,
    LockstepStates,
    Message,
    RoundStatus,
    RunStatus,
    SelectRequest,
    StateSample,
    SubmitReply,
)

Kind = Literal["publish", "inbox", "latest", "serve", "serve_json", "serve_batched", "serve_now", "ask"]
KeyFn = Callable[..., str]


@dataclass(frozen=True)
class Port:
    name: str
    kind: Kind
    key: KeyFn  # (keys, index, **key_args) -> key expression
    message: type[Message] | None  # what is published, or the request of a query
    reply: type[Message] | None = None  # queries only
    capacity: int = 64  # inboxes only
    per_learner: bool = False  # publish only: one publisher per learner index


def _learner(fn: Callable[[RunKeys, int], str]) -> KeyFn:
    return lambda keys, index, **_: fn(keys, index)


def _run(fn: Callable[[RunKeys], str]) -> KeyFn:
    return lambda keys, index, **_: fn(keys)


WIRING: dict[str, tuple[Port, ...]] = {
    "learner": (
        Port("status", "publish", _learner(RunKeys.learner_status), LearnerStatus),
        Port("states", "publish", _learner(RunKeys.learner_states), StateSample),
        Port("exploits", "publish", _learner(RunKeys.learner_exploits), ExploitReport),
        Port("commands", "inbox", _learner(RunKeys.learner_command), Command, capacity=64),
        # each sender submits on a key of its own: the key (and the login) is its identity
        Port("submit", "ask", _learner(lambda k, i: k.archive_submit_from("learner", i)), AgentSubmission,
             SubmitReply),
        # and asks on keys of its own: the archive queues and budgets each asker apart (pdo/wire/fair_queue.py)
        Port("select", "ask", _learner(lambda k, i: k.archive_select_from("learner", i)), SelectRequest,
             EliteBatchReply),
        Port("elite", "ask", lambda keys, index, elite_id: keys.archive_elite_from(elite_id, "learner", index), None,
             EliteBatchReply),
    ),
    "diversifier": (
        Port("states", "inbox", _run(lambda k: k.learner_states_all), StateSample, capacity=256),
        Port("rounds", "latest", _run(lambda k: k.coordinator_round), RoundStatus),
        Port("status", "publish", _run(lambda k: k.diversifier_status), DiversifierStatus),
        Port("commands", "inbox", _run(lambda k: k.diversifier_command), Command, capacity=16),
        Port("submit", "ask", _run(lambda k: k.archive_submit_from("diversifier")), AgentSubmission, SubmitReply),
        Port("select", "ask", _run(lambda k: k.archive_select_from("diversifier")), SelectRequest, EliteBatchReply),
    ),
    "archive": (
        Port("submit", "serve_batched", _run(lambda k: k.archive_submit_any), AgentSubmission, SubmitReply),
        Port("stats", "serve_now", _run(lambda k: k.archive_stats), None, ArchiveStatsReply),
        Port("elites", "serve_json", _run(lambda k: k.archive_elites), None, EliteListing),
        Port("elite", "serve", _run(lambda k: k.archive_elite_any), None, EliteBatchReply),  # tools, the viewer
        Port("elite_from", "serve", _run(lambda k: k.archive_elite_from_any), None, EliteBatchReply),
        Port("select", "serve", _run(lambda k: k.archive_select_any), SelectRequest, EliteBatchReply),
        Port("stats_out", "publish", _run(lambda k: k.archive_stats), ArchiveStatsReply),
        Port("commands", "inbox", _run(lambda k: k.archive_command), Command, capacity=16),
    ),
    "coordinator": (
        Port("statuses", "latest", _run(lambda k: k.learner_status_all), LearnerStatus),
        Port("diversifier", "latest", _run(lambda k: k.diversifier_status), DiversifierStatus),
        Port("exploits", "inbox", _run(lambda k: k.learner_exploits_all), ExploitReport, capacity=256),
        Port("round", "publish", _run(lambda k: k.coordinator_round), RoundStatus),
        Port("learner_commands", "publish", _learner(RunKeys.learner_command), Command, per_learner=True),
        Port("diversifier_command", "publish", _run(lambda k: k.diversifier_command), Command),
        Port("archive_command", "publish", _run(lambda k: k.archive_command), Command),
        Port("status", "serve_json", _run(lambda k: k.coordinator_status), None, RunStatus),
        Port("join", "serve", _run(lambda k: k.coordinator_join), JoinRequest, JoinReply),
        Port("archive_stats", "ask", _run(lambda k: k.archive_stats), None, ArchiveStatsReply),
        Port("archive_elites", "ask", _run(lambda k: k.archive_elites), None, EliteListing),
        Port("select", "ask", _run(lambda k: k.archive_select_from("coordinator")), SelectRequest, EliteBatchReply),
    ),
    # the DvD methods' lockstep (docs/methods/dvd.md): a learner joins it besides its own ports,
    # and the coordinator process runs the hub
    "lockstep_member": (
        Port("obs", "publish", _learner(RunKeys.lockstep_obs), LockstepObs),
        Port("outputs", "publish", _learner(RunKeys.lockstep_outputs), LockstepOutputs),
        Port("states", "inbox", _run(lambda k: k.lockstep_states), LockstepStates, capacity=16),
        Port("grads", "inbox", _learner(RunKeys.lockstep_grads), LockstepGrads, capacity=16),
    ),
    "lockstep_hub": (
        Port("obs", "inbox", _run(lambda k: k.lockstep_obs_all), LockstepObs, capacity=1024),
        Port("outputs", "inbox", _run(lambda k: k.lockstep_outputs_all), LockstepOutputs, capacity=1024),
        Port("states", "publish", _run(lambda k: k.lockstep_states), LockstepStates),
        Port("grads", "publish", _learner(RunKeys.lockstep_grads), LockstepGrads, per_learner=True),
    ),
}

_SERVE = ("serve", "serve_json", "serve_batched", "serve_now")


#: whose liveliness token each role watches ("*": every role's). Every worker stops when its
#: coordinator's has been gone a while (pdo/wire/process.py); a learner also waits out the archive's at
#: the end of a run (learner/worker.py); the coordinator follows every worker's (joins, restarts).
#: pdo/wire/access.py grants exactly these watches.
WATCHES: dict[str, tuple[str, ...]] = {"coordinator": ("*",), "learner": ("archive", "coordinator"),
                                       "diversifier": ("coordinator",), "archive": ("coordinator",)}


def watched_keys(role: str, keys: RunKeys) -> list[str]:
    """The liveliness keys ``role`` watches (:data:`WATCHES`)."""
    return [keys.alive_all if other == "*" else keys.alive(other) for other in WATCHES[role]]


class _Watches:
    def __init__(self, watches: list[Closeable]) -> None:
        self.watches = watches

    def close(self) -> None:
        for watch in self.watches:
            watch.close()


def watch_liveliness(bus: Bus, role: str, keys: RunKeys, on_change: Callable[[str, bool], None],
                     of: str | None = None) -> Closeable:
    """Watch what :data:`WATCHES` gives ``role``, or only the token of role ``of`` (one of them);
    ``on_change(token_key, alive)`` as :meth:`Bus.watch` calls it. Closing it ends every watch."""
    if of is not None and of not in WATCHES[role]:
        raise ValueError(f"role {role} does not watch {of}'s liveliness (pdo.wire.wiring.WATCHES)")
    wanted = watched_keys(role, keys) if of is None else [keys.alive(of)]
    return _Watches([bus.watch(key, on_change) for key in wanted])


def hold_liveliness(bus: Bus, role: str, keys: RunKeys, index: int = 0) -> Closeable:
    """``role``'s own liveliness token, present while the process lives."""
    return bus.token(keys.alive(role, index))


class _PerLearner:
    """Publishers to every learner index, made on first use (a run grows when learners join)."""

    def __init__(self, bus: Bus, port: Port, keys: RunKeys) -> None:
        self._bus, self._port, self._keys = bus, port, keys
        self._publishers: dict[int, Publisher] = {}

    def __getitem__(self, index: int) -> Publisher:
        if index not in self._publishers:
            self._publishers[index] = self._bus.publisher(self._port.key(self._keys, index))
        return self._publishers[index]

    def close(self) -> None:
        for publisher in self._publishers.values():
            publisher.close()


class Ports:
    """A role's connected ports by name (``ports.status.put(...)``, ``ports.commands.drain()``)."""

    def __init__(self, bus: Bus, role: str, keys: RunKeys, index: int) -> None:
        self.bus, self.role, self.keys, self.index = bus, role, keys, index
        self.server: QueryServer | None = None
        self._open: dict[str, Publisher | Inbox | Latest | _PerLearner] = {}
        self._ask = {port.name: port for port in WIRING[role] if port.kind == "ask"}

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["_open"][name]
        except KeyError:
            raise AttributeError(f"role {self.__dict__.get('role')} has no port {name!r}") from None

    def ask(self, name: str, message: Message | None = None, timeout: float = 10.0, **key_args: str) -> Any:
        """Send the query of ask-port ``name``; the reply as the port declares it (TransportError otherwise)."""
        port = self._ask[name]
        return self.bus.request(port.key(self.keys, self.index, **key_args), message, port.reply, timeout)

    def ask_json(self, name: str, timeout: float = 10.0, **key_args: str) -> dict:
        """Ask-port ``name`` of a server that answers in JSON (``serve_json``: the elites' listing, the
        run's status), its reply as the JSON mapping: for a picture or a table, not a typed message."""
        port = self._ask[name]
        return self.bus.request_json(port.key(self.keys, self.index, **key_args), timeout)

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
        for endpoint in self._open.values():
            endpoint.close()
        self._open.clear()


def connect(bus: Bus, role: str, keys: RunKeys, index: int = 0,
            handlers: Mapping[str, Callable] | None = None, limits: FairLimits | None = None) -> Ports:
    """Declare every port of ``role`` on ``bus``. ``handlers`` answer the role's serve ports, by name;
    ``limits``: how its query server shares its thread between askers (pdo/wire/fair_queue.py).

    A ``serve`` handler takes ``(request, key)`` (request decoded, or None when the port takes no
    payload); a ``serve_batched`` handler takes a list of decoded requests and returns the replies.
    """
    if role not in WIRING:
        raise ValueError(f"unknown role {role!r}; expected one of {', '.join(WIRING)}")
    handlers = dict(handlers or {})
    served = {port.name for port in WIRING[role] if port.kind in _SERVE}
    if set(handlers) != served:
        raise ValueError(f"role {role} serves {sorted(served)}; handlers given for {sorted(handlers)}")
    ports = Ports(bus, role, keys, index)
    for port in WIRING[role]:
        key = None if port.per_learner or port.kind == "ask" else port.key(keys, index)
        if port.kind == "publish":
            ports._open[port.name] = _PerLearner(bus, port, keys) if port.per_learner else bus.publisher(key)
        elif port.kind == "inbox":
            ports._open[port.name] = bus.inbox(key, port.message, port.capacity)
        elif port.kind == "latest":
            ports._open[port.name] = bus.latest(key, port.message)
        elif port.kind in _SERVE:
            ports.server = ports.server or bus.query_server(limits)
            _serve(ports.server, port, key, handlers[port.name])
    return ports


def _decoder(port: Port) -> Callable[[bytes | None], Message | None]:
    expected = port.message
    if expected is None:
        return lambda payload: None
    return lambda payload: protocol.decode(payload, expected)


def _serve(server: QueryServer, port: Port, key: str, handler: Callable) -> None:
    decode = _decoder(port)
    if port.kind == "serve_now":
        server.add_now(key, handler)
    elif port.kind == "serve_batched":
        server.add_batched(key, decode, handler)
    else:
        server.add(key, lambda payload, asked: handler(decode(payload), asked), json_replies=port.kind == "serve_json")


def table() -> str:
    """The wiring as a markdown table: role, port, kind, key, message, reply."""
    keys = RunKeys("RUN")
    lines = ["| role | port | kind | key | message | reply |", "| --- | --- | --- | --- | --- | --- |"]
    for role, ports in WIRING.items():
        for port in ports:
            args = {"elite_id": "ID"} if port.name == "elite" and port.kind == "ask" else {}
            key = re.sub(r"/learner/0(?=/|$)", "/learner/<i>", port.key(keys, 0, **args))
            message = port.message.__name__ if port.message else "-"
            reply = port.reply.__name__ if port.reply else ""
            lines.append(f"| {role} | {port.name} | {port.kind} | `{key}` | {message} | {reply} |")
    return "\n".join(lines)


__all__ = ["WIRING", "Closeable", "Port", "Ports", "connect", "table"]

if __name__ == "__main__":
    print(table())
