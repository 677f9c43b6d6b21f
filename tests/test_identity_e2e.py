"""Identity comes from the key and the login, never from a message's body (issue 29, item 1).

Real Zenoh sessions on 127.0.0.1: the coordinator's router with the run's generated ACL, the real
archive service logged in as ``archive``, and learners logged in with their own credentials."""

import io
import threading
import time
from pathlib import Path

import pytest
from rich.console import Console

from pdo.agent.schema import AgentSchema
from pdo.archive_service.service import serve_archive
from pdo.cli import app as cli
from pdo.config.loader import load_config
from pdo.coordinator.run import Coordinator
from pdo.wire import access, protocol
from pdo.wire.bus import RefusedError, TransportError
from pdo.wire.protocol import AgentSubmission, EliteInfo, LearnerStatus, SubmitReply
from pdo.wire.transport import ZenohBus, open_client
from pdo.wire.wiring import connect

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def _until(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture
def run(tmp_path, free_port):
    """A coordinator that hosts the router with the run's ACL (its workers not started), the archive
    service logged in as ``archive``, and the ports of learners 0 and 1, each logged in as itself."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=identity"])
    coordinator = Coordinator(config, tmp_path, console=Console(file=io.StringIO()))
    buses, stop = [], threading.Event()

    def bus(role: str, index: int = 0) -> ZenohBus:
        buses.append(ZenohBus(open_client(config.zenoh, login=access.login(tmp_path, role, index))))
        return buses[-1]

    archive = threading.Thread(target=serve_archive, args=(config, tmp_path, bus("archive"), stop))
    archive.start()
    learners = [connect(bus("learner", i), "learner", coordinator.keys, i) for i in range(2)]
    try:
        assert _until(lambda: coordinator.keeper.refresh_stats() is not None, 30.0)
        yield coordinator, learners
    finally:
        stop.set()
        archive.join(30.0)
        for ports in learners:
            ports.close()
        for b in buses:
            b.close()
        coordinator.close()


def test_a_learner_that_names_another_in_its_own_status_freezes_no_round(run, capsys):
    """The reproduced defect: logged in as learner-0, a LearnerStatus(learner=2) on learner-0's own
    key grew the population to 3, and the rounds waited for a learner 2 that never reported."""
    coordinator, learners = run
    keeper = coordinator.keeper
    forged = learners[0].bus.publisher(coordinator.keys.learner_status(0))  # its own key: the ACL lets it
    for evaluations in (1, 2, 3):
        for index, ports in enumerate(learners):
            ports.status.put(LearnerStatus(learner=index, evaluations=evaluations, env_steps=64 * evaluations,
                                           fitness=float(index)))
        forged.put(LearnerStatus(learner=2, evaluations=evaluations, env_steps=100, fitness=1e6))
        assert _until(lambda n=evaluations: keeper.update() is not None or keeper.schedule.number >= n), (
            f"round {evaluations} never came: population {keeper.population}")
    assert keeper.population == 2 and keeper.schedule.number == 3
    assert set(keeper.learner_steps()) == {0, 1}
    assert _until(lambda: coordinator.run_status().misattributed == 3)  # dropped and counted
    _pdo_status(coordinator)
    printed = capsys.readouterr().out
    assert "dropped 3 per-learner message(s) whose body named another learner" in printed, printed


def _pdo_status(coordinator: Coordinator) -> None:
    """``pdo status`` as the run's viewer, while the coordinator answers (its loop is not running here)."""
    argv = ["status", "--connect", coordinator.config.zenoh.listen[0], "--run-dir", str(coordinator.run_dir)]
    thread = threading.Thread(target=cli.main, args=(argv,))
    thread.start()
    while thread.is_alive():
        coordinator.ports.server.poll(timeout=0.05)


def _submission(name: str, learner: int | None) -> AgentSubmission:
    state = protocol.tensor_dict(AgentSchema.for_run(load_config(SMOKE)).example())
    return AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=1.0, descriptor=[0.0], learner=learner),
                           state=state)


def test_a_submission_is_the_learner_its_key_and_login_name(run):
    """Before the fix the archive stored whatever learner a submission's body named."""
    coordinator, learners = run
    with pytest.raises(RefusedError, match="names learner 2"):
        learners[0].ask("submit", _submission("forged", 2), timeout=10.0)
    assert learners[0].ask("submit", _submission("own", 0), timeout=10.0).inserted
    # another learner's submit key: the router's ACL drops the query, nobody answers
    with pytest.raises(TransportError, match="no valid reply"):
        learners[0].bus.request(coordinator.keys.archive_submit_from("learner", 1), _submission("as-1", 1),
                                SubmitReply, timeout=2.0)
    stats = coordinator.keeper.refresh_stats()
    assert stats.num_elites == 1 and stats.num_misattributed == 1
