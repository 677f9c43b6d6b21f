"""How a run ends: a stop reaches workers that subscribed late, joins are refused once the run
is over, and no worker outlives its coordinator. Real Zenoh sessions on 127.0.0.1."""

import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from rich.console import Console

from pdo.config import ZenohConfig
from pdo.config.loader import load_config
from pdo.coordinator.run import Coordinator
from pdo.records.run_lock import RunDirLocked
from pdo.records.runlog import RunLog, read_rows
from pdo.wire import protocol
from pdo.wire.keys import RunKeys
from pdo.wire.process import CoordinatorWatch
from pdo.wire.protocol import Command, JoinRequest
from pdo.wire.transport import ZenohBus, open_client, open_router

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


@pytest.fixture
def coordinator(tmp_path, free_port):
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=stoptest"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    yield coordinator
    coordinator.close()


def test_a_stop_reaches_a_worker_whose_subscriber_comes_late(coordinator):
    keys = RunKeys(coordinator.config.run_id)
    worker = open_client(coordinator.config.zenoh)
    token = worker.liveliness().declare_token(keys.alive("diversifier"))
    received = []

    def starting_up_slowly():
        time.sleep(2.0)  # still importing torch when the run ends: the first stop is lost
        commands = worker.declare_subscriber(keys.diversifier_command, zenoh.handlers.FifoChannel(16))
        received.append(protocol.decode(commands.recv().payload.to_bytes(), Command))
        commands.undeclare()
        token.undeclare()

    thread = threading.Thread(target=starting_up_slowly)
    try:
        assert _wait(lambda: ("diversifier", 0) in coordinator.alive, 5.0)
        thread.start()
        coordinator._send_stop([("diversifier", 0)])
        started = time.monotonic()
        coordinator._stop_remote(("diversifier",), timeout=20.0)
        elapsed = time.monotonic() - started
        thread.join(5.0)
    finally:
        worker.close()
    assert [c.action for c in received] == ["stop"]
    assert 1.5 < elapsed < 15.0  # it waited for the worker (about 3 s here), not for its 20 s timeout
    assert ("diversifier", 0) not in coordinator.alive


def test_joins_are_refused_once_the_run_is_over(coordinator):
    ask = JoinRequest(role="learner", host="elsewhere", pid=1)
    assert coordinator.join(ask).accepted
    coordinator.stopping = True
    reply = coordinator.join(ask.model_copy(update={"requested_index": 5}))
    assert not reply.accepted and "over" in reply.reason
    assert coordinator.population == 2  # a refused join does not grow the run


def test_a_join_beyond_the_next_index_or_max_population_is_refused_and_changes_nothing(coordinator):
    """The reproduced defect: index 100000 made the coordinator declare that many publishers, and
    any join at an index >= M kept a run without a wall-time limit from ever ending."""
    ask = JoinRequest(role="learner", host="elsewhere", pid=1)
    for index in (100_000, 3, 64):
        reply = coordinator.join(ask.model_copy(update={"requested_index": index}))
        assert not reply.accepted and "out of range" in reply.reason, reply
    assert coordinator.join(ask.model_copy(update={"requested_index": 2})).accepted  # the next one
    assert coordinator.join(ask.model_copy(update={"requested_index": 3})).accepted  # and the one after
    assert coordinator.population == 2  # rounds wait for a joiner only once it reports
    assert [e["event"] for e in read_rows(coordinator.run_dir / "events.csv")] == ["join", "join"]
    # the run's own learners at budget: the joiners, which never reported, do not hold its end
    budget = coordinator.config.budget.env_steps_per_learner
    publisher = coordinator.bus.publisher(coordinator.keys.learner_status(0))
    other = coordinator.bus.publisher(coordinator.keys.learner_status(1))
    for learner, channel in ((0, publisher), (1, other)):
        channel.put(protocol.LearnerStatus(learner=learner, env_steps=budget, finished=True))
    deadline = time.monotonic() + 10
    while not coordinator._learners_done():
        assert time.monotonic() < deadline, coordinator.keeper.learner_steps()
        time.sleep(0.05)


def test_a_learner_alive_but_silent_is_flagged_as_stalled(tmp_path, free_port):
    """The reproduced defect: a SIGSTOPped learner showed as alive for ever."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=stall",
                                 "zenoh.stall_after_s=0.6"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    try:
        assert coordinator.join(JoinRequest(role="learner", host="elsewhere", pid=1, requested_index=0)).accepted
        token = coordinator.bus.token(coordinator.keys.alive("learner", 0))
        coordinator.bus.publisher(coordinator.keys.learner_status(0)).put(
            protocol.LearnerStatus(learner=0, env_steps=64))
        deadline = time.monotonic() + 10
        while not [a for a in coordinator.run_status().actors if a.last_heard_s is not None and a.alive]:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        (fresh,) = coordinator.run_status().actors
        assert fresh.last_heard_s < 0.6 and not fresh.stalled
        time.sleep(0.8)
        (silent,) = coordinator.run_status().actors
        assert silent.alive and silent.stalled and silent.last_heard_s >= 0.6
        token.close()
    finally:
        coordinator.close()


def test_the_start_warns_when_the_disk_is_nearly_full(tmp_path, free_port):
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=disk",
                                 "logging.min_free_disk_mb=1e12"])  # more than any disk here
    output = io.StringIO()
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=output, width=200))
    coordinator.close()
    assert coordinator.low_disk and "MiB free for" in output.getvalue()


def test_a_log_line_that_cannot_be_written_is_counted_not_raised():
    """The reproduced defect: with the disk full, the coordinator died writing events.csv."""
    full = RunLog(Path("/dev/full"), ("time", "event"))
    for number in range(3):
        full.write({"time": number, "event": "restart"})
    assert full.dropped == 4  # the header and three rows
    full.close()


def test_a_second_coordinator_on_the_same_run_directory_is_refused(coordinator, free_port):
    config = coordinator.config.model_copy(update={"zenoh": ZenohConfig(listen=[f"tcp/127.0.0.1:{free_port + 1}"])})
    with pytest.raises(RunDirLocked, match=r"another coordinator \(pid \d+\) is using"):
        Coordinator(config, coordinator.run_dir, local_learners=False, local_services=False,
                    console=Console(file=io.StringIO()))
    assert len(read_rows(coordinator.run_dir / "events.csv")) == 0  # the refused one wrote nothing


def _pdo_worker(endpoint: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from pdo.cli.app import worker; worker()", "--connect",
                           endpoint, "--role", "learner", *args], capture_output=True, text=True, timeout=60)


def test_pdo_worker_is_turned_away_from_a_finished_run_with_status_3(coordinator, tmp_path):
    coordinator.stopping = True
    done = threading.Event()

    def serve():
        while not done.is_set():
            coordinator.ports.server.poll(timeout=0.05)

    thread = threading.Thread(target=serve)
    thread.start()
    try:
        result = _pdo_worker(coordinator.config.zenoh.listen[0], "--run-dir", str(tmp_path / "late"))
    finally:
        done.set()
        thread.join()
    assert result.returncode == 3, result.stderr
    assert "the run is over" in result.stderr
    assert not (tmp_path / "late").exists()


def test_pdo_worker_gives_up_clearly_when_no_coordinator_comes(free_port):
    started = time.monotonic()
    result = _pdo_worker(f"tcp/127.0.0.1:{free_port}", "--wait", "2")
    assert result.returncode not in (0, 3)
    assert "no coordinator to join" in result.stderr
    assert 2.0 < time.monotonic() - started < 20.0


def test_the_watch_stops_a_worker_only_after_its_coordinator_has_been_gone_long_enough(free_port):
    zconfig = ZenohConfig(listen=[f"tcp/127.0.0.1:{free_port}"])
    keys = RunKeys("watch")
    router = open_router(zconfig)
    token = router.liveliness().declare_token(keys.alive("coordinator"))
    worker = open_client(zconfig)
    stop = threading.Event()
    watch = CoordinatorWatch(ZenohBus(worker, owns_session=False), keys, stop, timeout=1.0)
    try:
        assert _wait(lambda: watch.present, 3.0)
        assert not stop.wait(2.5)  # a live coordinator: never
        token.undeclare()
        gone = time.monotonic()
        assert stop.wait(6.0)
        assert 0.9 < time.monotonic() - gone < 6.0
    finally:
        watch.close()
        worker.close()
        router.close()


def test_a_coordinator_that_comes_back_in_time_keeps_its_workers(free_port):
    zconfig = ZenohConfig(listen=[f"tcp/127.0.0.1:{free_port}"])
    keys = RunKeys("watch")
    router = open_router(zconfig)
    worker = open_client(zconfig)
    stop = threading.Event()
    watch = CoordinatorWatch(ZenohBus(worker, owns_session=False), keys, stop, timeout=2.0)
    try:
        time.sleep(1.0)  # no coordinator yet: the worker waits for one
        token = router.liveliness().declare_token(keys.alive("coordinator"))
        assert not stop.wait(3.0)
        token.undeclare()
        time.sleep(1.0)
        token = router.liveliness().declare_token(keys.alive("coordinator"))  # a token lives while referenced
        assert not stop.wait(3.0)
    finally:
        watch.close()
        worker.close()
        router.close()


def _children(pid: int) -> list[int]:
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in found]


def _running(pid: int) -> bool:
    """Alive and not a zombie (orphans are reparented to a reaper that may be slow)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


@pytest.mark.slow
@pytest.mark.long
def test_no_worker_outlives_a_killed_coordinator(tmp_path, free_port):
    """SIGKILL the coordinator (the router too): its workers, in sessions of their own, stop by
    themselves within seconds (``zenoh.coordinator_timeout_s``, the default) and save their state on
    the way out. The reproduced defect: at the old default of 60 s the learners trained on for a
    minute, so a quick ``--resume`` found the budget spent."""
    run = tmp_path / "run"
    coordinator = subprocess.Popen(
        [sys.executable, "-m", "pdo.cli", "run", str(SMOKE), "--run-dir", str(run),
         f"--set=zenoh.listen=[tcp/127.0.0.1:{free_port}]", "--set=run_id=orphans",
         "--set=budget.env_steps_per_learner=10000000"],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    workers: list[int] = []
    try:
        assert _wait(lambda: len(_children(coordinator.pid)) == 4, 90.0)  # archive, 2 learners, diversifier
        workers = _children(coordinator.pid)
        # both learners are training (a row per policy iteration), so they know the run's tokens
        assert _wait(lambda: all(read_rows(run / "learners" / str(i) / "progress.csv") for i in (0, 1)), 60.0)
        os.kill(coordinator.pid, signal.SIGKILL)
        coordinator.wait()
        killed = time.monotonic()
        assert _wait(lambda: not any(_running(p) for p in workers), 60.0)
        gone_s = time.monotonic() - killed
        print(f"workers gone {gone_s:.1f} s after the coordinator")
        assert gone_s < 20.0  # the lease (2.5 s), the 5 s timeout, an iteration and the save
    finally:
        for pid in workers:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
        if coordinator.poll() is None:
            coordinator.kill()
    for log in sorted((run / "logs").glob("*.log")):
        text = log.read_text()
        assert "no coordinator for 5 s: stopping" in text and "Traceback" not in text, (log.name, text[-2000:])
        if log.name.startswith("learner"):  # it did not wait out the 30 s for an archive that had gone too
            assert "gone; unacknowledged submissions stay in" in text or "not acknowledged" not in text, text[-2000:]
    assert (run / "archive" / "archive.pdoa").exists()  # the archive snapshotted on its way out
    for index in (0, 1):
        assert (run / "learners" / str(index) / "last.safetensors").exists()


def test_a_flood_of_joins_holds_a_few_indices_for_seconds_not_every_index(tmp_path, free_port):
    """The reproduced defect: 64 joins in 0.4 s reserved every index for 120 s, and a real worker was
    then refused. Now a host holds at most 2 unconfirmed joins and the run 8, for join_hold_s."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=flood",
                                 "zenoh.join_hold_s=2.0", "max_population=64"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    try:
        same_host = [coordinator.join(JoinRequest(role="learner", host="flood", pid=i)) for i in range(64)]
        spoofed = [coordinator.join(JoinRequest(role="learner", host=f"h{i}", pid=i)) for i in range(64)]
        accepted = [r for r in same_host + spoofed if r.accepted]
        assert len([r for r in same_host if r.accepted]) == 2 and len(accepted) == 8
        waiting = [r for r in same_host + spoofed if not r.accepted]
        assert all(r.retry_after_s is not None and r.retry_after_s <= 2.0 for r in waiting), waiting[0]
        real = coordinator.join(JoinRequest(role="learner", host="worker-host", pid=1))
        assert not real.accepted and real.retry_after_s is not None  # told to ask again, not refused for good
        time.sleep(real.retry_after_s + 0.05)
        real = coordinator.join(JoinRequest(role="learner", host="worker-host", pid=1))
        assert real.accepted and real.index == 0  # the flood's indices expired: the first free one
    finally:
        coordinator.close()


def test_a_worker_queued_behind_its_hosts_joins_waits_past_its_wait_for_the_router(tmp_path, free_port,
                                                                                    serve_queries):
    """The fresh-clone failure under load: four workers of one host, two held as starting up, and the
    others gave up when --wait (meant for the router to come up) ran out while the coordinator kept
    saying "ask again". A live coordinator's "ask again" is now followed past --wait."""
    import argparse
    import socket

    from pdo.cli.worker import _join

    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=queue",
                                 "zenoh.join_hold_s=2.0", "max_population=8"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    try:
        host = socket.gethostname()
        held = [coordinator.join(JoinRequest(role="learner", host=host, pid=i)) for i in range(2)]
        assert all(r.accepted for r in held)  # this host's two starting-up slots are taken
        args = argparse.Namespace(role="learner", index=None, wait=0.3, connect=[f"tcp/127.0.0.1:{free_port}"],
                                  shared_run_dir=None,
                                  zenoh_config=None, run_id="queue")
        stop = serve_queries(coordinator)
        started = time.monotonic()
        _keys, reply = _join(args)
        stop()
        assert reply.accepted, reply.reason
        assert reply.index == 0 and 1.0 < time.monotonic() - started < 30.0  # joined once the holds expired
    finally:
        coordinator.close()


def test_a_finished_learners_index_is_not_handed_to_the_next_worker(tmp_path, free_port):
    """The reproduced defect (tests/test_deploy.py, which hung): learner 0 trained its 1024 steps and
    exited while the host's second learner waited its turn to join, which was then given index 0
    again; learner 1 never came, and the run waited for it."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=done",
                                 "budget.env_steps_per_learner=1024"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    try:
        # learner 0's last status: at its budget, its token gone (what the keeper hears from a finished learner)
        coordinator.keeper.learner_steps = lambda: {0: 1024}
        reply = coordinator.join(JoinRequest(role="learner", host="h", pid=2))
        assert reply.accepted and reply.index == 1
        coordinator.keeper.learner_steps = lambda: {0: 512}  # not done: its index is free for a restart
        assert coordinator.join(JoinRequest(role="learner", host="h2", pid=3)).index == 0
    finally:
        coordinator.close()
