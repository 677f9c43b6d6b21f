"""The archive service's Zenoh shell in this process: real sessions on 127.0.0.1, the real loop."""

import functools
import threading
import time

import pytest

from pdo.agent.schema import AgentSchema
from pdo.archive_service.service import serve_archive
from pdo.config import RunConfig
from pdo.wire import protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteInfo, SubmitReply
from pdo.wire.transport import RefusedError, TransportError, ZenohBus, open_client, open_router, request, request_json


@functools.cache
def _agent() -> dict:
    """A state of the fixture's run layout (its default env), as the archive now requires."""
    return protocol.tensor_dict(AgentSchema.for_run(RunConfig()).example())


def _submission(name: str, fitness: float, descriptor=None) -> AgentSubmission:
    info = EliteInfo(id=name, fitness=fitness, descriptor=descriptor)
    return AgentSubmission(request_id=name, info=info, state=_agent())


@pytest.fixture
def service(tmp_path, free_port):
    port = free_port
    config = RunConfig(run_id="svc", archive={"kind": "grid", "dims": [4], "ranges": [[0.0, 1.0]]},
                       env={"descriptor": "mean_action"}, zenoh={"listen": [f"tcp/127.0.0.1:{port}"]})
    router = open_router(config.zenoh)
    archive_session, client = open_client(config.zenoh), open_client(config.zenoh)
    stop = threading.Event()
    bus = ZenohBus(archive_session, owns_session=False)
    thread = threading.Thread(target=serve_archive, args=(config, tmp_path, bus, stop))
    thread.start()
    try:
        yield config, client
    finally:
        stop.set()
        thread.join(timeout=10)
        for session in (client, archive_session, router):
            session.close()
    assert not thread.is_alive()


def test_refused_submissions_are_told_why_and_the_rest_are_served(service):
    config, client = service
    keys = RunKeys(config.run_id)
    # the service declares its queryables once its thread runs; a query nobody serves yet fails
    # at once, so wait by the clock (a loaded machine may take seconds), not by attempts
    deadline = time.monotonic() + 30.0
    while True:
        try:
            request_json(client, keys.archive_stats, timeout=0.5)
            break
        except TransportError:
            assert time.monotonic() < deadline, "the archive service never answered"
            time.sleep(0.1)
    reply = request(client, keys.archive_submit, _submission("good", 1.0, [0.5]), SubmitReply)
    assert reply.inserted and reply.cell == 2
    with pytest.raises(RefusedError, match="descriptor"):
        request(client, keys.archive_submit, _submission("no-descriptor", 2.0), SubmitReply)
    with pytest.raises(RefusedError, match="expected a agent_submission"):
        request(client, keys.archive_submit, SubmitReply(request_id="x", elite_id="x", inserted=True), SubmitReply)
    stats = request_json(client, keys.archive_stats)
    assert stats["num_elites"] == 1 and stats["num_submissions"] == 1 and stats["coverage"] == 0.25
    assert (stats["qd_score"], stats["qd_score_raw"], stats["qd_offset"]) == (1.0, 1.0, 0.0)  # `pdo archive stats`
    assert stats["qd_score_min"] == 0.0  # one elite: nothing above the archive's own minimum
    # a key nobody serves is a transport failure, not a refusal: the sender keeps and retries
    with pytest.raises(TransportError) as missing:
        request(client, "pdo/svc/nobody", None, SubmitReply, timeout=0.5)
    assert not isinstance(missing.value, RefusedError)
