"""Fair queues at the archive (issue 29, item 5), over real Zenoh on 127.0.0.1: the run's router with
its generated ACL, the real archive service logged in as ``archive``, learners logged in as themselves.

The reproduced defect: logged in as learner-0, 100 selects (top, k = 64, full states) in 0.14 s held
the next submission's acknowledgement for 12.8 s; the queue was unbounded, single queries were
answered before the submission batch, and queries whose asker had gone were still computed."""

import threading
import time
from pathlib import Path

import pytest
import zenoh

from pdo.agent.schema import AgentSchema
from pdo.archive_service.book import ArchiveBook
from pdo.archive_service.service import ArchiveService
from pdo.config import RunConfig
from pdo.config.loader import load_config
from pdo.wire import access, protocol
from pdo.wire.bus import RefusedError, TransportError, decode_any
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteBatchReply, EliteInfo, SelectRequest
from pdo.wire.transport import ZenohBus, open_client, open_router, request_json
from pdo.wire.wiring import connect

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke" / "pdo-pendulum.yaml"


def _config(port: int, **queries) -> RunConfig:
    data = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{port}]", "run_id=fair"]).model_dump(mode="json")
    data["archive"] = {"kind": "priority", "capacity": 128, "queries": queries}
    return RunConfig.model_validate(data)


def _submission(name: str, learner: int | None, fitness: float, config: RunConfig) -> AgentSubmission:
    state = protocol.tensor_dict(AgentSchema.for_run(config).example())
    return AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=fitness, descriptor=[0.0],
                                                           learner=learner), state=state)


class Run:
    """The router with the run's ACL, an archive of ``elites`` elites served by the real service (polled
    by the test, or by a thread as in the archive process), and learners 0 and 1."""

    def __init__(self, run_dir: Path, port: int, elites: int, **queries) -> None:
        self.run_dir, self.config = run_dir, (config := _config(port, **queries))
        self.keys = RunKeys(config.run_id)
        book = ArchiveBook(config.archive, run_dir / "archive", schema=AgentSchema.for_run(config))
        book.submit_many([_submission(f"e{i}", None, float(i), config) for i in range(elites)])
        book.close()
        self.sessions = [open_router(config.zenoh, access.prepare(config, run_dir))]
        self.service = ArchiveService(config, run_dir, ZenohBus(self.client("archive")))
        self.learners = [connect(ZenohBus(self.client("learner", i)), "learner", self.keys, i) for i in range(2)]
        viewer = self.client("viewer")
        deadline = time.monotonic() + 30
        while True:  # the archive's queryables have reached the router
            try:
                request_json(viewer, self.keys.archive_stats, timeout=1.0)
                break
            except TransportError:
                assert time.monotonic() < deadline, "the archive never answered"
        time.sleep(0.3)
        self.computed = 0  # selects the archive computed
        select = self.service.book.select
        self.service.book.select = lambda request: (setattr(self, "computed", self.computed + 1), select(request))[1]
        self._stop, self._thread = threading.Event(), None

    def client(self, role: str, index: int = 0) -> zenoh.Session:
        self.sessions.append(open_client(self.config.zenoh, login=access.login(self.run_dir, role, index)))
        return self.sessions[-1]

    def serve(self) -> None:
        def loop() -> None:
            while not self._stop.is_set():
                self.service.poll(timeout=0.05)

        self._thread = threading.Thread(target=loop, daemon=True)
        self._thread.start()

    def ask_select(self, learner: int, request: SelectRequest, timeout: float = 60.0):
        """A select sent and not waited for (a flood): the Zenoh receiver of its replies."""
        session = self.learners[learner].bus.session
        return session.get(self.keys.archive_select_from("learner", learner), payload=protocol.encode(request),
                           timeout=timeout)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(60)
        stuck = self._thread is not None and self._thread.is_alive()  # a daemon: it ends with the sessions
        if not stuck:
            self.service.close()
        for ports in self.learners:
            ports.close()
        for session in reversed(self.sessions):
            session.close()
        assert not stuck, "the archive's serving loop did not stop within 60 s"


@pytest.fixture
def run(tmp_path, free_port):
    made = []

    def start(elites: int = 8, **queries) -> Run:
        made.append(Run(tmp_path, free_port, elites, **queries))
        return made[-1]

    yield start
    for r in made:
        r.close()


def _errors(receivers, wait_s: float = 0.0, until: int | None = None) -> list[str]:
    """The error replies that have come back, waiting up to ``wait_s`` for the rest (or for ``until`` errors)."""
    deadline, errors = time.monotonic() + wait_s, []
    pending = list(receivers)
    while True:
        still = []
        for receiver in pending:
            try:
                reply = receiver.try_recv()
            except zenoh.ZError:  # closed: its replies have all come
                continue
            if reply is None:
                still.append(receiver)
            elif reply.ok is None:
                errors.append(reply.err.payload.to_bytes().decode(errors="replace"))
            elif isinstance(decoded := decode_any(reply.ok.payload.to_bytes()), protocol.ErrorReply):
                errors.append(decoded.error)
        pending = still
        if not pending or time.monotonic() >= deadline or (until is not None and len(errors) >= until):
            return errors
        time.sleep(0.02)


def _timed(call) -> float:
    started = time.monotonic()
    call()
    return time.monotonic() - started


def test_a_select_flood_from_one_learner_does_not_hold_another_learners_submission(run, capsys):
    """The reproduced defect: 100 selects (top, k = 64, full states) from learner-0 in a burst; the next
    submission, learner-1's, waited for all of them (12.8 s in the issue)."""
    r = run(elites=64, states_per_select=64)  # the flood: selects of 64 full states
    r.serve()
    learner1 = r.learners[1]
    alone = _timed(lambda: learner1.ask("submit", _submission("alone", 1, 0.5, r.config), timeout=60.0))
    one_select = _timed(lambda: learner1.ask("select", SelectRequest(mode="top", k=64), timeout=60.0))
    started = time.monotonic()
    flood = [r.ask_select(0, SelectRequest(mode="top", k=64)) for _ in range(100)]
    sent = time.monotonic() - started
    time.sleep(0.5)  # the flood is at the archive
    during = _timed(lambda: learner1.ask("submit", _submission("during", 1, 0.6, r.config), timeout=120.0))
    busy = [e for e in _errors(flood) if e.startswith("busy:")]
    with capsys.disabled():
        print(f"\nflood of 100 selects sent in {sent:.3f} s; a submission alone {alone:.3f} s, one k=64 select "
              f"{one_select:.3f} s, the submission during the flood {during:.3f} s; {len(busy)} answered busy")
    assert during < max(2.0, 3 * one_select) + alone, (during, one_select, alone)
    # the bound took effect; how many were answered while the flood was still being sent depends on the
    # machine's load (91 busy on an idle one, 79 beside training runs), so the exact bound is tested with
    # the serving loop stopped (test_an_askers_queries_beyond_its_bound_are_answered_busy_at_once...)
    assert len(busy) >= 100 // 2


def test_an_askers_queries_beyond_its_bound_are_answered_busy_at_once_and_cost_nothing(run):
    r = run()  # not served: whatever is answered comes from the transport's thread
    bound = r.config.archive.queries.per_asker
    flood = [r.ask_select(0, SelectRequest(mode="top", k=1)) for _ in range(bound + 4)]
    other = r.ask_select(1, SelectRequest(mode="top", k=1))
    started = time.monotonic()
    errors = _errors(flood, wait_s=10.0, until=4)  # the queued ones wait for a poll; the refused come back
    assert len(errors) == 4 and time.monotonic() - started < 5.0, errors
    assert _errors(flood, wait_s=0.5) == []  # and no more
    assert all(e.startswith(f"busy: learner/0 already has {bound} queries queued") for e in errors), errors
    assert r.computed == 0 and r.service.stats().num_queries_busy == 4
    for _ in range(100):  # the queued ones, and learner 1's, are answered as usual
        r.service.poll(timeout=0.05)
        if r.computed == bound + 1:
            break
    assert r.computed == bound + 1
    assert _errors([other], wait_s=10.0) == []


def test_a_query_whose_asker_has_gone_is_dropped_uncomputed(run):
    r = run(max_age_s=0.5, states_per_select=64)
    gone = r.ask_select(0, SelectRequest(mode="top", k=64), timeout=0.5)  # the asker's timeout passes
    time.sleep(1.0)
    r.service.poll()
    assert r.computed == 0 and r.service.stats().num_queries_expired == 1
    assert [reply.ok for reply in gone] in ([], [None])  # no answer: it timed out, or was finished unanswered
    fresh = r.ask_select(0, SelectRequest(mode="top", k=1))
    for _ in range(100):
        r.service.poll(timeout=0.05)
        if r.computed:
            break
    assert r.computed == 1 and _errors([fresh], wait_s=10.0) == []


def test_an_identity_over_its_budget_of_elite_states_is_refused_while_another_is_served(run):
    r = run(select_states=8, select_window_s=3600.0)
    r.serve()
    learner0, learner1 = r.learners
    assert len(learner0.ask("select", SelectRequest(mode="top", k=8), timeout=30.0).elites) == 8
    with pytest.raises(RefusedError, match=r"over budget: learner/0 asked for 8 elite state\(s\), 0 left of 8"):
        learner0.ask("select", SelectRequest(mode="top", k=8), timeout=30.0)
    with pytest.raises(RefusedError, match="over budget: learner/0 asked for 1"):
        learner0.ask("elite", timeout=30.0, elite_id="e3")
    assert len(learner0.ask("select", SelectRequest(mode="top", k=8, parts="info"), timeout=30.0).elites) == 8  # ids
    assert len(learner1.ask("select", SelectRequest(mode="top", k=8), timeout=30.0).elites) == 8
    assert r.computed == 3
    assert r.service.stats().num_queries_over_budget == 2


def test_each_learner_asks_on_its_own_keys_only(run):
    """The router's ACL: learner-0 cannot ask as learner 1, nor on the bare keys (the tools' shared queue)."""
    r = run()
    r.serve()
    learner0 = r.learners[0]
    assert learner0.ask("elite", timeout=30.0, elite_id="e3").elites[0].info.id == "e3"
    for key in (r.keys.archive_select_from("learner", 1), r.keys.archive_select,
                r.keys.archive_elite_from("e3", "learner", 1), r.keys.archive_elite("e3")):
        message = SelectRequest(mode="top", k=1) if "select" in key else None
        with pytest.raises(TransportError, match="no valid reply"):
            learner0.bus.request(key, message, EliteBatchReply, timeout=2.0)


def test_one_select_of_more_states_than_states_per_select_is_refused_uncomputed(run):
    """A single select of 256 full states held the serving thread for seconds (the sustained flood of
    bench/select_flood.py): an identity may be handed at most archive.queries.states_per_select at once."""
    r = run(elites=64, states_per_select=16)
    r.serve()
    learner0 = r.learners[0]
    with pytest.raises(RefusedError, match=r"learner/0 asked for 17 elite states in one select, at most 16"):
        learner0.ask("select", SelectRequest(mode="top", k=17), timeout=30.0)
    assert r.computed == 0
    assert len(learner0.ask("select", SelectRequest(mode="top", k=16), timeout=30.0).elites) == 16
    assert len(learner0.ask("select", SelectRequest(mode="top", k=64, parts="info"), timeout=30.0).elites) == 64
