"""The sender of a message is the one its key names (pdo/wire/identity.py), and every receiving port of
the bus drops and counts a body that names another (issue 29, item 1). The same rule over real
Zenoh with the run's ACL: tests/test_identity_e2e.py."""

import numpy as np
import pytest

from pdo.wire import identity, protocol
from pdo.wire.bus import LocalBus, RefusedError
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import (
    AgentSubmission,
    EliteInfo,
    ExploitReport,
    LearnerStatus,
    LockstepObs,
    LockstepOutputs,
    StateSample,
    SubmitReply,
)
from pdo.wire.wiring import WIRING, connect

KEYS = RunKeys("who")
OBS = protocol.WireTensor.from_array(np.zeros((2, 3), np.float32))


def _submission(learner=None, origin="reward", parent=None) -> AgentSubmission:
    info = EliteInfo(id="a", fitness=1.0, learner=learner, origin=origin)
    return AgentSubmission(request_id="a", info=info, state={}, parent=parent)


def test_a_key_names_its_sender():
    assert identity.sender_of_key(KEYS.learner_status(3)) == ("learner", 3)
    assert identity.sender_of_key(KEYS.lockstep_obs(7)) == ("learner", 7)
    assert identity.sender_of_key(KEYS.archive_submit_from("learner", 2)) == ("learner", 2)
    assert identity.sender_of_key(KEYS.archive_submit_from("diversifier")) == ("diversifier", 0)
    for nobody in (KEYS.archive_submit, KEYS.coordinator_round, KEYS.archive_elite("e1"), "elsewhere/learner/1"):
        assert identity.sender_of_key(nobody) is None
    assert identity.by_learner({KEYS.learner_status(1): "a", KEYS.learner_status(4): "b", "x/y": "c"}) == {
        1: "a", 4: "b"}


@pytest.mark.parametrize("message", [
    LearnerStatus(learner=2, env_steps=100, evaluations=1),
    StateSample(learner=2, env_steps=0, obs=OBS),
    ExploitReport(learner=2, requested="e1"),
    LockstepObs(learner=2, seq=0, obs=OBS),
    LockstepOutputs(learner=2, step=0, outputs={"means": OBS}),
])
def test_a_body_that_names_another_learner_than_its_key_disagrees(message):
    assert identity.disagreement(KEYS.learner(2) + "/any", message) is None
    assert "names learner 2 on a key of learner 0" in identity.disagreement(KEYS.learner(0) + "/any", message)
    assert "no learner" in identity.disagreement(KEYS.coordinator_round, message)


def test_a_submission_is_its_key_senders():
    own = KEYS.archive_submit_from("learner", 0)
    assert identity.disagreement(own, _submission(0)) is None
    assert "names learner 2" in identity.disagreement(own, _submission(2))
    assert "names learner None" in identity.disagreement(own, _submission(None))
    assert "origin reward, no parent" in identity.disagreement(own, _submission(0, "diversity", parent="p"))
    assert "origin reward, no parent" in identity.disagreement(own, _submission(0, parent="p"))
    diversifier = KEYS.archive_submit_from("diversifier")
    assert identity.disagreement(diversifier, _submission(None, "diversity", parent="p")) is None
    assert "names learner 1" in identity.disagreement(diversifier, _submission(1, "diversity", parent="p"))
    assert identity.disagreement(KEYS.archive_submit, _submission(None)) is None  # a tool's: names nobody
    assert "names learner 0" in identity.disagreement(KEYS.archive_submit, _submission(0))


def test_every_receiving_port_drops_and_counts_a_body_that_names_another_learner():
    bus = LocalBus()
    coordinator = connect(bus, "coordinator", KEYS, handlers={"status": lambda *_: None, "join": lambda *_: None})
    diversifier = connect(bus, "diversifier", KEYS)
    hub = connect(bus, "lockstep_hub", KEYS)
    learner = connect(bus, "learner", KEYS, 0)
    member = connect(bus, "lockstep_member", KEYS, 0)
    other = 2  # learner 0's own keys, bodies naming learner 2
    for _ in range(2):
        learner.status.put(LearnerStatus(learner=0, env_steps=1))
        learner.status.put(LearnerStatus(learner=other, env_steps=100))
        learner.states.put(StateSample(learner=other, env_steps=0, obs=OBS))
        learner.exploits.put(ExploitReport(learner=other, requested="e1"))
        member.obs.put(LockstepObs(learner=other, seq=0, obs=OBS))
        member.outputs.put(LockstepOutputs(learner=other, step=0, outputs={"means": OBS}))
    assert {s.learner for s in coordinator.statuses.snapshot().values()} == {0}
    for inbox in (coordinator.exploits, diversifier.states, hub.obs, hub.outputs):
        assert inbox.drain() == [] and inbox.misattributed == 2
    assert coordinator.statuses.misattributed == 2
    learner.states.put(StateSample(learner=0, env_steps=0, obs=OBS))  # its own goes through
    assert [m.learner for m in diversifier.states.drain()] == [0]
    for ports in (coordinator, diversifier, hub, learner, member):
        ports.close()


def test_a_batched_server_refuses_and_counts_a_submission_that_names_another_learner():
    bus = LocalBus()
    (port,) = [p for p in WIRING["archive"] if p.name == "submit"]
    server = bus.query_server()
    stored = []
    server.add_batched(port.key(KEYS, 0), lambda payload: protocol.decode(payload, AgentSubmission),
                       lambda requests: [stored.append(r) or SubmitReply(request_id=r.request_id,
                                                                         elite_id=r.request_id, inserted=True)
                                         for r in requests])
    learner = connect(bus, "learner", KEYS, 0)
    with pytest.raises(RefusedError, match="names learner 2"):
        learner.ask("submit", _submission(2))
    assert learner.ask("submit", _submission(0)).inserted
    assert [s.info.learner for s in stored] == [0] and server.misattributed == 1
    learner.close()
    server.close()
