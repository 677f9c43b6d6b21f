"""Every method of the paper runs from its smoke config in processes mode (real processes, real
Zenoh on 127.0.0.1) on the same learners, archive and evaluation, and its archive fills; a DvD
learner killed mid-run rejoins the lockstep."""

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
from pdo.wire.keys import RunKeys
from pdo.wire.transport import TransportError, open_client, request_json

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke"
pytestmark = pytest.mark.slow
# iterations of 2 x 64 steps, one evaluation before training and one after each: three for the
# single learners; six for the population methods, so that an exploitation ordered at round 2 is
# carried out before the last iteration both when a loaded machine delays the order and when an
# idle one runs the learners' last iterations before it arrives (four were too few for the latter)
STEPS = {"ppo": 384, "ppg": 384, "ddes": 384}
POPULATION_STEPS = 768
POPULATION_ITERATIONS = POPULATION_STEPS // 128
METHODS = {
    "ppo": SMOKE / "ppo-pendulum.yaml",
    "ppg": SMOKE / "ppg-pendulum.yaml",
    "pbt": SMOKE / "pbt-pendulum.yaml",
    "dvd": SMOKE / "dvd-pendulum.yaml",
    "dse_ucb": SMOKE / "dse-ucb-pendulum.yaml",
    "edo_cs": SMOKE / "edo-cs-pendulum.yaml",
    "ddes": SMOKE / "ddes-hopper.yaml",
}  # pdo itself: tests/test_service_e2e.py


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_from_its_smoke_config_and_fills_the_archive(method, tmp_path, free_port):
    run = tmp_path / method
    steps = STEPS.get(method, POPULATION_STEPS)
    overrides = [f"budget.env_steps_per_learner={steps}", f"zenoh.listen=[tcp/127.0.0.1:{free_port}]"]
    if method not in STEPS:
        overrides.append("exploitation.start_steps=0")
    summary = pdo.run(METHODS[method], mode="processes", overrides=overrides, run_dir=run)
    record = pdo.load_run(run)
    assert summary.method == method and record.config.method == method
    assert summary.learner_env_steps == [steps] * record.config.population
    assert summary.stats.num_elites >= 1 and summary.stats.num_submissions >= 3 * record.config.population
    assert len(record.archive) == summary.stats.num_elites
    assert {e.origin for e in record.archive} == {"reward"}  # no method but pdo has a diversity phase
    if method in ("dvd", "dse_ucb", "edo_cs"):
        lockstep = read_rows(run / "lockstep.csv")
        # iterations x 2 epochs x 4 minibatches of 32 per learner, each answered by every member
        # (a learner that starts late steps its first minibatches alone: members, not a count)
        assert all(s["answered"] == s["members"] for s in lockstep)
        per_learner = POPULATION_ITERATIONS * 2 * 4
        assert [sum(str(i) in s["answered"].split() for s in lockstep) for i in (0, 1)] == [per_learner] * 2
        assert [s["weight"] for s in lockstep[:8]] == ["0.0"] * 8  # lambda is 0 until the second round
        rounds = read_rows(run / "rounds.csv")
        assert rounds[0]["lambda"] == "0.0" and all(r["lambda"] in ("0.0", "0.5") for r in rounds)
    if method in ("pbt", "dvd", "dse_ucb", "edo_cs"):
        assert summary.exploitations >= 1
    if method == "edo_cs":  # every learner loads the fittest elite of its cluster
        exploited = {e["index"] for e in read_rows(run / "events.csv") if e["event"] == "exploit"}
        assert exploited == {"0", "1"}


def _client(port: int, deadline_s: float = 60.0):
    deadline = time.monotonic() + deadline_s
    while True:
        try:
            return open_client(ZenohConfig(), [f"tcp/127.0.0.1:{port}"])
        except Exception:  # the coordinator's router is not listening yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def _status(session, keys: RunKeys) -> dict | None:
    try:
        return request_json(session, keys.coordinator_status, timeout=5.0)
    except TransportError:
        return None


@pytest.mark.long
def test_a_dvd_learner_killed_mid_run_rejoins_the_lockstep(tmp_path, free_port):
    run = tmp_path / "run"
    run_id = f"dvd-kill-{free_port}"
    command = [sys.executable, "-m", "pdo.cli", "run", str(SMOKE / "dvd-pendulum.yaml"),
               "--run-dir", str(run), f"--set=zenoh.listen=[tcp/127.0.0.1:{free_port}]", f"--set=run_id={run_id}",
               "--set=budget.env_steps_per_learner=1024", "--set=zenoh.access_control=false"]
    coordinator = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    session = _client(free_port)
    keys = RunKeys(run_id)
    try:
        deadline = time.monotonic() + 120
        status = None
        while time.monotonic() < deadline:  # both learners past their first checkpoint, in the lockstep
            status = _status(session, keys)
            learners = [a for a in (status or {}).get("actors", []) if a["role"] == "learner"]
            if len(learners) == 2 and all(a["lockstep_steps"] >= 20 for a in learners):
                break
            time.sleep(0.3)
        else:
            raise AssertionError(f"the learners never reached the lockstep: {status}")
        assert status["method"] == "dvd" and status["bandit"]["algorithm"] == "thompson"
        assert status["lockstep"]["steps"] >= 20 and status["lockstep"]["last_answered"] == [0, 1]
        shown = subprocess.run([sys.executable, "-m", "pdo.cli", "status", "--connect",
                                f"tcp/127.0.0.1:{free_port}"], capture_output=True, text=True, timeout=60).stdout
        assert "bandit (thompson): lambda" in shown and "lockstep: " in shown and "s waiting" in shown, shown
        victim = next(a for a in status["actors"] if a["role"] == "learner" and a["index"] == 1)
        os.kill(victim["pid"], signal.SIGKILL)
        killed = time.time()
        output, _ = coordinator.communicate(timeout=240)
    finally:
        session.close()
        if coordinator.poll() is None:
            coordinator.kill()
        subprocess.run(["pkill", "-9", "-f", str(run)], capture_output=True)
    assert coordinator.returncode == 0, output
    events = read_rows(run / "events.csv")
    assert any(e["event"] == "restart" and e["role"] == "learner" and e["index"] == "1" for e in events)
    steps = read_rows(run / "lockstep.csv")
    after = [s for s in steps if float(s["time"]) > killed]
    back = [float(s["time"]) for s in after if s["answered"] == "0 1"]
    assert back  # the restarted learner is back in the determinant
    alone = sum(s["answered"] != "0 1" for s in after)
    print(f"learner 1 back in the lockstep {back[0] - killed:.1f} s after its SIGKILL; {alone} steps without it")
    assert all(s["answered"] in ("0", "1", "0 1") for s in steps)
    summary = pdo.load_run(run).summary
    assert summary.learner_env_steps == [1024, 1024] and summary.stats.num_elites > 0
