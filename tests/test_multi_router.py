"""One router per host: a run whose learners sit behind other routers (``pdo router``), one peered
with the coordinator's router and one peered with that one, runs to its budget. Each learner's only
TCP connection is to its own router (checked with ``ss`` while it trains)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

import pdo
from pdo.wire.transport import free_tcp_ports

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
pytestmark = [pytest.mark.slow, pytest.mark.long]


def _pdo(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pdo.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _peer_ports(pid: int) -> set[int]:
    """The remote ports of a process's established TCP connections."""
    shown = subprocess.run(["ss", "-Htnp", "state", "established"], capture_output=True, text=True).stdout
    return {int(line.split()[3].rsplit(":", 1)[1]) for line in shown.splitlines() if f"pid={pid}," in line}


def test_learners_behind_two_more_routers_run_to_the_budget(tmp_path):
    first, second, third = free_tcp_ports(3)
    run = tmp_path / "run"
    coordinator = _pdo("run", str(SMOKE), "--run-dir", str(run), "--no-local-learners",
                       f"--set=zenoh.listen=[tcp/127.0.0.1:{first}]", f"--set=run_id=routers-{first}",
                       "--set=budget.env_steps_per_learner=768", "--set=zenoh.access_control=false")
    routers = [_pdo("router", "--listen", f"tcp/127.0.0.1:{second}", "--connect", f"tcp/127.0.0.1:{first}"),
               _pdo("router", "--listen", f"tcp/127.0.0.1:{third}", "--connect", f"tcp/127.0.0.1:{second}")]
    learners = []
    try:
        for index, port in enumerate((second, third)):  # learner 0 one hop from the coordinator, learner 1 two
            learners.append(_pdo("worker", "--connect", f"tcp/127.0.0.1:{port}", "--role", "learner",
                                 "--run-dir", str(tmp_path / f"learner{index}"), "--wait", "60"))
        seen: list[set[int]] = [set(), set()]
        deadline = time.monotonic() + 120
        while coordinator.poll() is None and time.monotonic() < deadline:
            failed = [learner for learner in learners if learner.poll() not in (None, 0)]
            assert not failed, failed[0].communicate()[0]
            for index, learner in enumerate(learners):
                seen[index] |= _peer_ports(learner.pid)
            time.sleep(0.5)
        output, _ = coordinator.communicate(timeout=120)
        assert coordinator.returncode == 0, output
        learner_outputs = [learner.communicate(timeout=60)[0] for learner in learners]
        assert all(learner.returncode == 0 for learner in learners), learner_outputs
    finally:
        for process in (coordinator, *routers, *learners):
            if process.poll() is None:
                process.terminate()
        for process in (coordinator, *routers, *learners):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
    assert seen == [{second}, {third}], seen  # each learner talked to its own router and to nothing else
    summary = pdo.load_run(run).summary
    assert summary.learner_env_steps == [768, 768]
    assert summary.stats.num_elites > 0 and summary.stats.num_submissions >= 2 * 3
    assert all("joined run" in out for out in learner_outputs)
