"""The PDO service end to end: real processes, real Zenoh on 127.0.0.1, smoke-sized configs."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdo.archive_service import load_archive
from pdo.config import ZenohConfig
from pdo.wire.keys import RunKeys
from pdo.wire.transport import TransportError, open_client, request_json

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
pytestmark = pytest.mark.slow


def _coordinator(run_dir: Path, port: int, *overrides: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "pdo.cli", "run", str(SMOKE), "--run-dir", str(run_dir),
               f"--set=zenoh.listen=[tcp/127.0.0.1:{port}]", f"--set=run_id=e2e-{port}",
               *[f"--set={o}" for o in overrides]]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, COLUMNS="200"))


def _pdo(port: int, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdo.cli", *args, "--connect", f"tcp/127.0.0.1:{port}"],
                          capture_output=True, text=True, timeout=timeout)


def _finish(process: subprocess.Popen, timeout: float = 240.0) -> str:
    output, _ = process.communicate(timeout=timeout)
    assert process.returncode == 0, output
    return output


def _stop_everything(coordinator: subprocess.Popen, run: Path) -> None:
    """After a failure: stop the coordinator cleanly, then any worker of this run still alive."""
    if coordinator.poll() is None:
        coordinator.send_signal(signal.SIGTERM)
        try:
            coordinator.wait(60)
        except subprocess.TimeoutExpired:
            coordinator.kill()
    subprocess.run(["pkill", "-9", "-f", str(run.parent)], capture_output=True)  # the remote worker too


def _rows(path: Path) -> list[dict]:
    with open(path) as handle:
        return list(csv.DictReader(handle))


def _wait_json(port: int, *args: str, deadline_s: float = 60.0, check=lambda data: True) -> dict:
    """Poll the ``pdo`` command itself until its JSON passes ``check``."""
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        result = _pdo(port, *args)
        if result.returncode == 0:
            data = json.loads(result.stdout)
            if check(data):
                return data
        time.sleep(0.5)
    raise AssertionError(f"pdo {' '.join(args)} never answered as expected: {result.stdout} {result.stderr}")


def _wait_reply(session, key: str, deadline_s: float = 60.0, check=lambda data: True) -> dict:
    """Poll one query from this process (a ``pdo`` process per poll costs a core-second of imports)."""
    deadline = time.monotonic() + deadline_s
    error: Exception | None = None
    while time.monotonic() < deadline:
        try:
            data = request_json(session, key, timeout=5.0)
            if check(data):
                return data
        except TransportError as exc:  # the archive is restarting, say
            error = exc
        time.sleep(0.3)
    raise AssertionError(f"{key} never answered as expected ({error})")


def test_pdo_run_fills_the_archive_from_both_phases_in_parallel(tmp_path, free_port):
    port = free_port
    run = tmp_path / "run"
    coordinator = _coordinator(run, port, "budget.env_steps_per_learner=2048")
    try:
        output = _finish(coordinator)
    finally:
        _stop_everything(coordinator, run)
    assert "finished" in output
    archive = load_archive(run / "archive" / "archive.pdoa")
    assert len(archive) > 0
    # both phases put agents into the archive on merit; later agents may displace either kind, so
    # the final grid cannot show it, the learners' acknowledged outcomes and the phases' log do
    submitted = [row for i in range(2) for row in _rows(run / "learners" / str(i) / "submissions.csv")]
    assert submitted and any(row["inserted"] == "1" for row in submitted)
    assert {row["id"] for row in submitted if row["inserted"] == "1"} >= {e.id for e in archive if e.origin == "reward"}
    phases = _rows(run / "diversifier" / "phases.csv")
    assert sum(int(p["inserted"]) for p in phases) > 0
    assert {e.origin for e in archive} <= {"reward", "diversity"}
    # exploitation happened and a learner took an archive agent's state
    events = _rows(run / "events.csv")
    assert any(e["event"] == "exploit" for e in events)
    assert any(_rows(run / "learners" / str(i) / "exploits.csv") for i in range(2))
    _check_rounds_agree(run, output)
    # the auxiliary phase ran while the learners trained
    phases = [(float(p["started_at"]), float(p["ended_at"])) for p in _rows(run / "diversifier" / "phases.csv")]
    assert phases
    for index in range(2):
        times = [float(row["time"]) for row in _rows(run / "learners" / str(index) / "progress.csv")]
        assert any(start < times[-1] and end > times[0] for start, end in phases), (phases, times[0], times[-1])
    assert (run / "metrics.png").exists() and (run / "archive.png").exists()


def _check_rounds_agree(run: Path, output: str) -> None:
    """rounds.csv, events.csv and phases.csv tell one story, and it is the public code's rule:
    from the start on (256 steps and 2 elites), one exploitation and one phase due per round."""
    rounds = _rows(run / "rounds.csv")
    assert [int(r["round"]) for r in rounds] == list(range(1, len(rounds) + 1)) and len(rounds) >= 4
    started = [r for r in rounds if r["started"] == "1"]
    assert started and all(int(r["env_steps"]) >= 256 for r in started)
    assert all(r["started"] == "1" for r in rounds[rounds.index(started[0]):])
    assert all((r["exploit_learner"] != "") == (r["started"] == "1") for r in rounds)
    assert all((r["diversify"] == "1") == (r["started"] == "1") for r in rounds)
    # each exploitation command is accounted for: done (by the learner's report) or not done
    outcomes = [e for e in _rows(run / "events.csv") if e["event"].startswith("exploit")]
    assert len(outcomes) == len(started)
    for event in outcomes:
        number = int(event["detail"].split(":")[0].removeprefix("round "))
        assert rounds[number - 1]["exploit_learner"] == event["index"]
    # every phase answers a round that called for one; the skipped ones are counted
    due_rounds = [int(r["round"]) for r in rounds if r["diversify"] == "1"]
    for phase in _rows(run / "diversifier" / "phases.csv"):
        assert int(phase["round"]) in due_rounds
        assert int(phase["phases_due"]) == due_rounds.index(int(phase["round"])) + 1
    phases = _rows(run / "diversifier" / "phases.csv")
    assert sum(1 + int(p["rounds_skipped"]) for p in phases) <= len(due_rounds)
    assert f"{len(rounds)}" in output.split("rounds", 1)[1].split("\n", 1)[0]


@pytest.mark.long  # 32 s: in `pytest -m long` (CI runs it), to keep the default suite under 10 minutes
def test_status_join_kill_and_restart_lose_nothing(tmp_path, free_port):
    port = free_port
    run = tmp_path / "run"
    # a budget no learner reaches: the test ends the run with SIGTERM (the wall-clock limit is a backstop)
    # a worker from another terminal joins over plain TCP, which has no credentials: access control off
    # (tests/test_access_control.py runs a whole run with it on)
    coordinator = _coordinator(run, port, "budget.env_steps_per_learner=10000000", "budget.wall_time_s=400",
                               "exploitation.interval_steps=100000000", "learner.eval_interval=4",
                               "zenoh.access_control=false")
    session = None
    try:
        # the commands a user types, then the same queries from this process
        status = _wait_json(port, "status", "--json", check=lambda d: len(d["actors"]) >= 3)
        assert {a["role"] for a in status["actors"]} >= {"archive", "learner"}
        stats = _wait_json(port, "archive", "stats", check=lambda d: d["num_elites"] > 0)
        assert {"num_elites", "coverage", "qd_score", "max_fitness"} <= set(stats)
        session = open_client(ZenohConfig(), [f"tcp/127.0.0.1:{port}"])
        keys = RunKeys(f"e2e-{port}")

        # a worker started separately joins through the router and contributes
        worker = subprocess.Popen(
            [sys.executable, "-c", "from pdo.cli.app import worker; worker()", "--connect",
             f"tcp/127.0.0.1:{port}", "--role", "learner", "--run-dir", str(tmp_path / "remote")],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

        # SIGKILL a learner mid-run: the supervisor restarts it from its checkpoint
        learner0 = next(a for a in status["actors"] if a["role"] == "learner" and a["index"] == 0)
        _wait_reply(session, keys.archive_stats, check=lambda d: d["num_submissions"] >= 4)
        os.kill(learner0["pid"], signal.SIGKILL)
        _wait_reply(session, keys.coordinator_status, check=lambda d: any(
            a["role"] == "learner" and a["index"] == 0 and a["restarts"] >= 1 and a["alive"] for a in d["actors"]))

        # SIGKILL the archive: every acknowledged elite survives its restart
        before = _wait_reply(session, keys.archive_elites)
        actors = _wait_reply(session, keys.coordinator_status)["actors"]
        archive_pid = next(a["pid"] for a in actors if a["role"] == "archive")
        os.kill(archive_pid, signal.SIGKILL)
        after = _wait_reply(session, keys.archive_elites,
                            check=lambda d: len(d["elites"]) >= len(before["elites"]))
        survivors = {e["id"] for e in after["elites"]}
        lost = [e["id"] for e in before["elites"] if e["id"] not in survivors]
        # an elite may only leave by being beaten (the grid keeps one per cell), never by the restart
        beaten = {e["cell"] for e in before["elites"] if e["id"] in lost}
        assert all(any(a["cell"] == cell for a in after["elites"]) for cell in beaten)

        _wait_reply(session, keys.coordinator_status, check=lambda d: any(
            a["role"] == "learner" and a["index"] == 2 and a["env_steps"] > 0 for a in d["actors"]))
        coordinator.send_signal(signal.SIGTERM)  # the run stops cleanly: learners get a stop command
        output = _finish(coordinator)
        worker_output, _ = worker.communicate(timeout=120)
        assert worker.returncode == 0, worker_output
        assert "joined run" in worker_output
        remote = next((tmp_path / "remote").glob("learners/*"))
        assert _rows(remote / "progress.csv") and not list((remote / "pending").glob("*.msg"))
    finally:
        if session is not None:
            session.close()
        _stop_everything(coordinator, run)
    events = _rows(run / "events.csv")
    assert any(e["event"] == "restart" and e["role"] == "learner" for e in events)
    assert any(e["event"] == "restart" and e["role"] == "archive" for e in events)
    assert any(e["event"] == "join" for e in events)
    assert "finished" in output
    final = load_archive(run / "archive" / "archive.pdoa")
    assert len(final) >= len(before["elites"])  # grid cells, once filled, stay filled
    for index in (0, 1):  # every local learner's evaluated agents were acknowledged
        assert not list((run / "learners" / str(index) / "pending").glob("*.msg"))
