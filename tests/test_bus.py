"""The bus contract, on both transports: the in-process bus must behave as Zenoh does.

Each contract test runs on a LocalBus and on a ZenohBus (a real router session on 127.0.0.1,
and a client session for the other side), so the serial runner cannot drift from the service.
"""

import threading
import time

import pytest

from pdo.config import ZenohConfig
from pdo.wire.bus import LocalBus, RefusedError, TransportError, intersects
from pdo.wire.protocol import Command, RoundStatus, SubmitReply
from pdo.wire.transport import ZenohBus, open_client, open_router


@pytest.fixture(params=["local", "zenoh"])
def buses(request, free_port):
    """Two ends of one bus: (server side, client side)."""
    if request.param == "local":
        bus = LocalBus()
        yield bus, bus
        bus.close()
        return
    zconfig = ZenohConfig(listen=[f"tcp/127.0.0.1:{free_port}"])
    server, client = ZenohBus(open_router(zconfig)), ZenohBus(open_client(zconfig))
    time.sleep(0.1)  # the client's declarations reach the router
    yield server, client
    client.close()
    server.close()


def _until(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


class _Serving:
    """A query server polled on a thread of its own, as a role's loop does."""

    def __init__(self, bus, setup):
        self.ready, self.stop = threading.Event(), threading.Event()
        self.thread = threading.Thread(target=self._loop, args=(bus, setup), daemon=True)
        self.thread.start()
        assert self.ready.wait(5)

    def _loop(self, bus, setup):
        server = bus.query_server()
        setup(server)
        self.ready.set()
        while not self.stop.is_set():
            server.poll(timeout=0.02)
        server.close()

    def close(self):
        self.stop.set()
        self.thread.join(5)


def test_a_publish_to_nobody_is_lost_and_inboxes_keep_order(buses):
    server, client = buses
    publisher = client.publisher("pdo/t/learner/0/command")
    publisher.put(Command(action="stop", reason="before anyone listened"))
    time.sleep(0.15)  # routed, to nobody
    inbox = server.inbox("pdo/t/learner/*/command", Command)
    time.sleep(0.15)
    assert inbox.drain() == []
    for reason in ("a", "b", "c"):
        publisher.put(Command(action="stop", reason=reason))
    received = []
    assert _until(lambda: received.extend(inbox.drain()) or len(received) == 3)
    assert [c.reason for c in received] == ["a", "b", "c"]
    publisher.close()
    inbox.close()


def test_latest_keeps_the_newest_message_per_key(buses):
    server, client = buses
    latest = server.latest("pdo/t/coordinator/round", RoundStatus)
    time.sleep(0.15)
    publisher = client.publisher("pdo/t/coordinator/round")
    for number in (1, 2, 3):
        publisher.put(RoundStatus(round=number, env_steps=number * 10, started=False, phases_due=0))
    assert _until(lambda: [s.round for s in latest.snapshot().values()] == [3])
    assert list(latest.snapshot()) == ["pdo/t/coordinator/round"]
    latest.close()


def test_a_query_nobody_serves_fails_and_one_not_answered_times_out(buses):
    server, client = buses
    with pytest.raises(TransportError, match="no valid reply"):
        client.request("pdo/t/archive/stats", None, SubmitReply, timeout=0.5)
    # a server that exists but whose thread never polls it: the asker waits its timeout, then gives up
    made = []

    def make():
        made.append(server.query_server())
        made[0].add("pdo/t/archive/select", lambda payload, key: SubmitReply(request_id="x", elite_id="x",
                                                                            inserted=True))

    maker = threading.Thread(target=make)
    maker.start()
    maker.join()
    queryable = made[0]
    time.sleep(0.15)
    started = time.monotonic()
    with pytest.raises(TransportError):
        client.request("pdo/t/archive/select", None, SubmitReply, timeout=0.5)
    assert 0.4 < time.monotonic() - started < 5.0
    queryable.close()


def test_queries_are_answered_refused_with_a_reason_and_a_bug_does_not_end_the_server(buses):
    server, client = buses
    calls = []

    def handler(payload, key):
        calls.append(key)
        if len(calls) == 2:
            raise ValueError("bad input, nothing changed")
        if len(calls) == 3:
            raise RuntimeError("a bug")
        return SubmitReply(request_id=key.rsplit("/", 1)[1], elite_id="e", inserted=True)

    serving = _Serving(server, lambda s: s.add("pdo/t/archive/elite/*", handler))
    try:
        time.sleep(0.15)
        assert client.request("pdo/t/archive/elite/a1", None, SubmitReply, timeout=5).request_id == "a1"
        with pytest.raises(RefusedError, match="bad input"):
            client.request("pdo/t/archive/elite/a2", None, SubmitReply, timeout=5)
        with pytest.raises(RefusedError, match="internal error: RuntimeError: a bug"):
            client.request("pdo/t/archive/elite/a3", None, SubmitReply, timeout=5)
        assert client.request("pdo/t/archive/elite/a4", None, SubmitReply, timeout=5).request_id == "a4"
        with pytest.raises(TransportError, match="unexpected submit_reply"):
            client.request("pdo/t/archive/elite/a5", None, RoundStatus, timeout=5)
    finally:
        serving.close()
    assert calls == [f"pdo/t/archive/elite/a{i}" for i in range(1, 6)]


def test_batched_queries_get_one_reply_each(buses):
    server, client = buses
    batches = []

    def handle(requests):
        batches.append(len(requests))
        return [SubmitReply(request_id=r.reason, elite_id=r.reason, inserted=True) for r in requests]

    from pdo.wire import protocol

    serving = _Serving(server, lambda s: s.add_batched("pdo/t/archive/submit",
                                                       lambda p: protocol.decode(p, Command), handle))
    try:
        time.sleep(0.15)
        reply = client.request("pdo/t/archive/submit", Command(action="stop", reason="r1"), SubmitReply, timeout=5)
        assert reply.request_id == "r1"
        with pytest.raises(RefusedError, match="expected a command"):
            client.request("pdo/t/archive/submit", RoundStatus(round=1, env_steps=0, started=False, phases_due=0),
                           SubmitReply, timeout=5)
    finally:
        serving.close()
    assert batches == [1]  # the refused one never reached the handler


def test_liveliness_tokens_are_seen_present_first_and_when_gone(buses):
    server, client = buses
    token = client.token("pdo/t/alive/learner/0")
    time.sleep(0.15)
    seen = []
    watch = server.watch("pdo/t/alive/**", lambda key, alive: seen.append((key, alive)))
    assert _until(lambda: seen == [("pdo/t/alive/learner/0", True)])
    token.close()
    assert _until(lambda: seen[-1] == ("pdo/t/alive/learner/0", False))
    watch.close()


def test_the_in_process_bus_answers_a_query_asked_on_the_servers_own_thread_at_once():
    bus = LocalBus()
    server = bus.query_server()
    server.add("pdo/t/archive/stats", lambda payload, key: SubmitReply(request_id="s", elite_id="s", inserted=False))
    started = time.monotonic()
    assert bus.request("pdo/t/archive/stats", None, SubmitReply, timeout=5).request_id == "s"
    assert time.monotonic() - started < 0.5
    server.close()
    with pytest.raises(TransportError):
        bus.request("pdo/t/archive/stats", None, SubmitReply, timeout=0.1)


def test_a_full_in_process_inbox_drops_its_oldest_message_and_counts_it():
    bus = LocalBus()
    inbox = bus.inbox("pdo/t/x", Command, capacity=2)
    publisher = bus.publisher("pdo/t/x")
    for reason in "abc":
        publisher.put(Command(action="stop", reason=reason))
    assert [c.reason for c in inbox.drain()] == ["b", "c"] and bus.dropped == 1


@pytest.mark.parametrize(("a", "b", "expected"), [
    ("pdo/r/learner/0/status", "pdo/r/learner/*/status", True),
    ("pdo/r/learner/0/status", "pdo/r/learner/*", False),
    ("pdo/r/alive/learner/3", "pdo/r/alive/**", True),
    ("pdo/r/alive", "pdo/r/alive/**", True),
    ("pdo/*/coordinator/status", "pdo/run/coordinator/status", True),
    ("pdo/run/coordinator/status", "pdo/run/coordinator/join", False),
    ("pdo/**/status", "pdo/r/learner/1/status", True),
    ("pdo/r/archive/elite/*", "pdo/r/archive/elite", False),
])
def test_key_expressions_intersect_as_zenoh_defines(a, b, expected):
    assert intersects(a, b) is expected and intersects(b, a) is expected
