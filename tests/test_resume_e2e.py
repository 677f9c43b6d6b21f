"""A run whose coordinator is SIGKILLed resumes with ``pdo run --resume RUN_DIR``: every elite
acknowledged before the kill is in the final archive, the rounds go on from where they were, and
the run ends at its budget. Real processes, real Zenoh on 127.0.0.1, access control on."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pdo
from pdo.config import ZenohConfig
from pdo.records.runlog import read_rows
from pdo.wire.access import login
from pdo.wire.keys import RunKeys
from pdo.wire.transport import open_client, request_json

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
# the kill comes after 6 elites (about 3 rounds); the learners outlive it by zenoh.coordinator_timeout_s
# (3 s) and must not reach their budget in that time, or the resumed session has no round left to count
# (2048 and 4096 steps were too few on an idle machine)
BUDGET = 8192
pytestmark = [pytest.mark.slow, pytest.mark.long]


def test_a_killed_coordinator_resumes_and_loses_no_acknowledged_elite(tmp_path, free_port):
    run = tmp_path / "run"
    endpoint = f"tcp/127.0.0.1:{free_port}"
    first = subprocess.Popen(
        [sys.executable, "-m", "pdo.cli", "run", str(SMOKE), "--run-dir", str(run),
         f"--set=zenoh.listen=[{endpoint}]", "--set=zenoh.coordinator_timeout_s=3", "--set=run_id=resume",
         f"--set=budget.env_steps_per_learner={BUDGET}", "--set=archive={kind: priority, capacity: 100000}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    second = None
    try:
        deadline, before, session = time.monotonic() + 120, [], None
        while time.monotonic() < deadline:  # nothing is evicted from this archive: what is listed stays
            try:  # as the viewer, with the run's credentials (they appear once the coordinator is up)
                session = session or open_client(ZenohConfig(), [endpoint], login=login(run, "viewer"))
                before = [e["id"] for e in request_json(session, RunKeys("resume").archive_elites)["elites"]]
                if len(before) >= 6:
                    break
            except Exception:
                pass
            time.sleep(0.2)
        if session is not None:
            session.close()
        assert len(before) >= 6, "the run never filled its archive"
        rounds_before = len(read_rows(run / "rounds.csv"))
        elapsed_before = float(read_rows(run / "metrics.csv")[-1]["elapsed_s"])
        os.kill(first.pid, signal.SIGKILL)
        first.wait()
        killed = time.monotonic()
        second = subprocess.Popen([sys.executable, "-m", "pdo.cli", "run", "--resume", str(run)],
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
    assert record.summary.complete and record.summary.env_steps == 2 * BUDGET
    # the second session's clock goes on from the first's: wall time counts both, each once
    elapsed = [float(r["elapsed_s"]) for r in read_rows(run / "metrics.csv")]
    assert elapsed == sorted(elapsed) and record.summary.wall_s > elapsed_before
    numbers = [int(r["round"]) for r in read_rows(run / "rounds.csv")]
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) > rounds_before  # going on, no repeats
    assert any(e["event"] == "resume" for e in read_rows(run / "events.csv"))
