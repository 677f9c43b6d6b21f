"""A run whose coordinator is SIGKILLed resumes with ``pdo run --resume RUN_DIR``: every elite
acknowledged before the kill is in the final archive, the rounds go on from where they were, and
the run ends at its budget. Real processes, real Zenoh on 127.0.0.1, access control on."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pdo
from pdo.runlog import read_rows

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
BUDGET = 8192
pytestmark = pytest.mark.slow


def _pdo(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdo.coordinator.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_a_killed_coordinator_resumes_and_loses_no_acknowledged_elite(tmp_path, free_port):
    run = tmp_path / "run"
    endpoint = f"tcp/127.0.0.1:{free_port}"
    first = subprocess.Popen(
        [sys.executable, "-m", "pdo.coordinator.cli", "run", str(SMOKE), "--run-dir", str(run),
         f"--set=zenoh.listen=[{endpoint}]", "--set=zenoh.coordinator_timeout_s=3", "--set=run_id=resume",
         f"--set=budget.env_steps_per_learner={BUDGET}", "--set=archive={kind: priority, capacity: 100000}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    second = None
    try:
        deadline, before = time.monotonic() + 120, []
        while time.monotonic() < deadline:  # nothing is evicted from this archive: what is listed stays
            listed = _pdo("archive", "elites", "--connect", endpoint, "--run-dir", str(run), timeout=30)
            if listed.returncode == 0:
                before = [e["id"] for e in json.loads(listed.stdout)["elites"]]
                if len(before) >= 6:
                    break
            time.sleep(0.5)
        assert len(before) >= 6, "the run never filled its archive"
        rounds_before = len(read_rows(run / "rounds.csv"))
        os.kill(first.pid, signal.SIGKILL)
        first.wait()
        killed = time.monotonic()
        second = subprocess.Popen([sys.executable, "-m", "pdo.coordinator.cli", "run", "--resume", str(run)],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        output, _ = second.communicate(timeout=300)
        assert second.returncode == 0, output
        print(f"resumed run finished {time.monotonic() - killed:.1f} s after the kill")
    finally:
        for process in (first, second):
            if process is not None and process.poll() is None:
                process.kill()
        subprocess.run(["pkill", "-9", "-f", str(run)], capture_output=True)
    record = pdo.load_run(run)
    after = {e.id for e in record.archive}
    assert set(before) <= after, sorted(set(before) - after)
    assert record.summary.learner_env_steps == [BUDGET, BUDGET]
    numbers = [int(r["round"]) for r in read_rows(run / "rounds.csv")]
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) > rounds_before  # going on, no repeats
    assert any(e["event"] == "resume" for e in read_rows(run / "events.csv"))
