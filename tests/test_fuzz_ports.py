"""Hostile bytes at every queryable and subscriber of the archive, the coordinator and the DvD
lockstep hub, over real Zenoh on 127.0.0.1: random bytes, random msgpack documents, and valid
messages of every type with bytes flipped or cut. Nothing crashes, nothing hangs, and each role
still answers a well-formed request afterwards."""

import io
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rich.console import Console

from pdo.agent.schema import AgentSchema
from pdo.archive_service.service import serve_archive
from pdo.config import ZenohConfig
from pdo.config.loader import load_config
from pdo.coordinator.lockstep_hub import HubThread
from pdo.coordinator.run import Coordinator
from pdo.wire import codec, protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteInfo, LockstepObs, SubmitReply, WireTensor
from pdo.wire.transport import ZenohBus, open_client, request, request_json
from pdo.wire.wiring import WIRING

pytestmark = pytest.mark.slow
SMOKE = "configs/smoke/dvd-pendulum.yaml"
COUNTS: dict[str, int] = {}

_json = st.recursive(st.none() | st.booleans() | st.integers(-2**63, 2**63 - 1) | st.floats() | st.text(max_size=20)
                     | st.binary(max_size=64),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner,
                                                                                  max_size=4), max_leaves=12)


def _valid_messages() -> list[bytes]:
    """One valid message of several types, to be mutated."""
    tensor = WireTensor.from_array(np.ones((2, 3), np.float32))
    info = EliteInfo(id="fuzz", fitness=1.0, descriptor=[0.0])
    return [protocol.encode(m) for m in (
        AgentSubmission(request_id="fuzz", info=info, state={"w": tensor}),
        protocol.SelectRequest(mode="top", k=2),
        protocol.JoinRequest(role="learner", host="h", pid=1),
        protocol.Command(action="stop"),
        LockstepObs(learner=0, seq=0, obs=tensor),
        protocol.LockstepOutputs(learner=0, step=0, outputs={"means": tensor, "stds": tensor}),
    )]


@st.composite
def hostile(draw) -> bytes:
    kind = draw(st.sampled_from(["bytes", "msgpack", "typed", "mutated"]))
    if kind == "bytes":
        return draw(st.binary(max_size=512))
    if kind == "msgpack":
        return codec.pack(draw(_json))
    if kind == "typed":  # the right envelope, the wrong contents
        body = draw(st.dictionaries(st.text(max_size=12), _json, max_size=6))
        return codec.pack({"type": draw(st.sampled_from(sorted(protocol.message_types()))), **body})
    data = bytearray(draw(st.sampled_from(_valid_messages())))
    for _ in range(draw(st.integers(1, 4))):
        position = draw(st.integers(0, len(data) - 1))
        data[position] = draw(st.integers(0, 255))
    return bytes(data[: draw(st.integers(1, len(data)))])


def _keys(role: str, keys: RunKeys) -> tuple[list[str], list[str]]:
    """The keys a role serves and those it subscribes to, from the wiring (index 0)."""
    served, heard = [], []
    for port in WIRING[role]:
        args = {"elite_id": "x"} if port.name == "elite" else {}
        if port.kind.startswith("serve"):
            served.append(port.key(keys, 0, **args).replace("*", "fuzz"))
        elif port.kind in ("inbox", "latest"):
            heard.append(port.key(keys, 0, **args).replace("*", "0"))
    return served, heard


def _attack(client, served: list[str], heard: list[str], payload: bytes, counter: str) -> None:
    for key in served:
        for _reply in client.get(key, payload=payload, timeout=2.0):
            pass
    for key in heard:
        client.put(key, payload)
    COUNTS[counter] = COUNTS.get(counter, 0) + 1


@pytest.fixture
def router(free_port):
    zconfig = ZenohConfig(listen=[f"tcp/127.0.0.1:{free_port}"])
    from pdo.wire.transport import open_router
    session = open_router(zconfig)
    yield zconfig
    session.close()


def test_the_archive_survives_every_hostile_input(tmp_path, router):
    config = load_config("configs/smoke/pdo-pendulum.yaml", ["run_id=fuzz-archive"]).model_copy(
        update={"zenoh": router})
    keys = RunKeys(config.run_id)
    serving, client = open_client(router), open_client(router)
    stop = threading.Event()
    thread = threading.Thread(target=serve_archive, args=(config, tmp_path, ZenohBus(serving, owns_session=False),
                                                          stop))
    thread.start()
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                request_json(client, keys.archive_stats, timeout=0.5)
                break
            except Exception:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        served, heard = _keys("archive", keys)
        served_safe = [k for k in served]
        heard_safe = [k for k in heard if not k.endswith("/command")]  # a valid stop would end it, by design

        @settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
        @given(payload=hostile())
        def attack(payload):
            _attack(client, served_safe, heard_safe, payload, "archive")

        attack()
        assert thread.is_alive()
        reply = request(client, keys.archive_submit, AgentSubmission(
            request_id="after", info=EliteInfo(id="after", fitness=-1.0, descriptor=[0.0]),
            state=protocol.tensor_dict(AgentSchema.for_run(config).example())), SubmitReply)
        assert reply.elite_id == "after"
        assert request_json(client, keys.archive_stats)["num_submissions"] >= 1
    finally:
        stop.set()
        thread.join(timeout=15)
        client.close()
        serving.close()
    assert not thread.is_alive()
    print(f"archive: {COUNTS['archive']} hostile inputs x {len(served_safe)} queryables + {len(heard_safe)} "
          "subscribers")


def test_the_coordinator_and_the_lockstep_hub_survive_every_hostile_input(tmp_path, free_port):
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=fuzz-coordinator"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    assert isinstance(coordinator.hub, HubThread)
    keys = RunKeys(config.run_id)
    client = open_client(config.zenoh)
    done = threading.Event()

    def serve():
        while not done.is_set():
            coordinator.ports.server.poll(timeout=0.02)

    thread = threading.Thread(target=serve)
    thread.start()
    try:
        served, heard = _keys("coordinator", keys)
        _, hub_heard = _keys("lockstep_hub", keys)
        heard += hub_heard

        @settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
        @given(payload=hostile())
        def attack(payload):
            _attack(client, served, heard, payload, "coordinator")

        attack()
        assert thread.is_alive() and coordinator.hub._thread.is_alive() and coordinator.hub.errors == 0
        status = request_json(client, keys.coordinator_status)
        assert status["run_id"] == config.run_id
        joined = request(client, keys.coordinator_join, protocol.JoinRequest(role="learner", host="h", pid=1),
                         protocol.JoinReply)
        assert joined.accepted and joined.index == 0
    finally:
        done.set()
        thread.join(timeout=10)
        client.close()
        coordinator.close()
    print(f"coordinator and hub: {COUNTS['coordinator']} hostile inputs x {len(served)} queryables + "
          f"{len(heard)} subscribers")


def test_a_learner_and_the_diversifier_survive_every_hostile_input(tmp_path, router):
    from pdo.diversifier.worker import DiversifierWorker
    from pdo.learner.worker import LearnerWorker

    # PDO's workers (a DvD learner would wait out its lockstep timeout at every step with no hub here)
    config = load_config("configs/smoke/pdo-pendulum.yaml", ["run_id=fuzz-workers"]).model_copy(
        update={"zenoh": router})
    keys = RunKeys(config.run_id)
    sessions = [open_client(router) for _ in range(3)]
    learner = LearnerWorker(config, 0, tmp_path, ZenohBus(sessions[0], owns_session=False))
    diversifier = DiversifierWorker(config, tmp_path, ZenohBus(sessions[1], owns_session=False), threading.Event())
    heard = sorted({*_keys("learner", keys)[1], *_keys("diversifier", keys)[1]})
    try:
        @settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
        @given(payload=hostile())
        def attack(payload):
            _attack(sessions[2], [], heard, payload, "workers")

        attack()
        time.sleep(0.5)
        learner.iterate()  # commands and lockstep messages that decode are obeyed or skipped; none raises
        diversifier.step()
    finally:
        learner.close()
        diversifier.close()
        for session in sessions:
            session.close()
    print(f"learner and diversifier: {COUNTS['workers']} hostile inputs x {len(heard)} subscribers")


def test_a_dvd_learners_lockstep_inboxes_survive_every_hostile_input(router):
    """The two subscribers only a DvD learner has: the hub's states and its own gradients."""
    import torch

    from pdo.learner.joint_term import JointTerm
    from pdo.learner.ppo import PPOLearner
    from pdo.wire.wiring import connect

    config = load_config(SMOKE, ["run_id=fuzz-lockstep"]).model_copy(update={"zenoh": router})
    keys = RunKeys(config.run_id)
    member, attacker = open_client(router), open_client(router)
    ports = connect(ZenohBus(member, owns_session=False), "lockstep_member", keys, 0)
    learner = PPOLearner(config, 0)
    term = JointTerm(ports, 0, "w2", timeout_s=0.5)
    heard = _keys("lockstep_member", keys)[1]
    try:
        @settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
        @given(payload=hostile())
        def attack(payload):
            _attack(attacker, [], heard, payload, "lockstep")

        attack()
        time.sleep(0.3)
        rollout = learner.collect_rollout()
        obs = rollout.obs.flatten(0, 1)[:8]
        loss = learner.policy(obs)[0].square().mean()
        term.minibatch_step(loss, rollout.raw_obs.reshape(-1, rollout.raw_obs.shape[-1])[:8], learner.policy,
                            learner.obs_normalizer, torch.optim.SGD(learner._parameters, lr=0.1), clip=lambda: None)
        assert term.counters.steps == 1 and term.counters.missed == 1  # no hub here: it stepped alone
    finally:
        ports.close()
        learner.close()
        member.close()
        attacker.close()
    print(f"DvD learner's lockstep: {COUNTS['lockstep']} hostile inputs x {len(heard)} subscribers")
