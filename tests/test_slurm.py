"""The Slurm launcher against a real single-node cluster (tests/slurm_cluster.py): an experiment of
two tiny runs through ``pdo experiment --launcher slurm`` to the end, and again with nothing to do."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from slurm_cluster import single_node_cluster  # tests/ is on sys.path (pytest rootdir)

from pdo.records.summary import Summary

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.long


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with single_node_cluster(tmp_path_factory.mktemp("slurm")) as env:
        yield env


def test_an_experiment_runs_to_the_end_as_slurm_jobs_and_is_not_repeated(cluster, tmp_path):
    spec = {"name": "slurm-smoke", "tasks": ["pendulum"], "seeds": [0],
            "methods": [{"name": "ppo", "config": str(ROOT / "configs/smoke/ppo-pendulum.yaml")},
                        {"name": "pdo", "config": str(ROOT / "configs/smoke/pdo-pendulum.yaml")}],
            "set": ["budget.env_steps_per_learner=256"],
            "slurm": {"cpus_per_run": 1, "mem_gb": 2, "time_min": 10}}
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    out = tmp_path / "exp"
    command = [sys.executable, "-m", "pdo.experiments.runner", str(tmp_path / "spec.yaml"), "--out", str(out),
               "--launcher", "slurm"]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600, env=os.environ | cluster)
    log = first.stdout + first.stderr
    print(log)
    assert first.returncode == 0, log
    jobs = json.loads((out / "slurm" / "jobs.json").read_text())
    assert sorted(jobs) == ["pendulum-pdo-s0", "pendulum-ppo-s0"] and len(set(jobs.values())) == 2
    for name, job in jobs.items():
        assert f"submitted {name}: job {job}, 1 cpus" in log
        assert f"done {name} (job {job}: COMPLETED)" in log
        assert Summary.load(out / "runs" / name).complete
    assert {v["state"] for v in json.loads((out / "status.json").read_text()).values()} == {"done"}
    again = subprocess.run(command, capture_output=True, text=True, timeout=120, env=os.environ | cluster)
    assert again.returncode == 0 and "2 already finished, 0 on the cluster" in again.stdout, again.stdout
    assert "submitted" not in again.stdout


def _steps(job: str, env: dict) -> set[str]:
    shown = subprocess.run(["squeue", "-h", "-s", "-j", job, "-o", "%i"], capture_output=True, text=True, env=env)
    return set(shown.stdout.split())


def _job_state(job: str, env: dict) -> str:
    shown = subprocess.run(["scontrol", "show", "job", "-o", job], capture_output=True, text=True, env=env).stdout
    return next((f.removeprefix("JobState=") for f in shown.split() if f.startswith("JobState=")), "")


def test_one_run_spans_two_srun_steps_with_a_router_each(cluster, tmp_path):
    """deploy/slurm/pdo-run.sbatch on one node: step 0 the coordinator and its router, step 1 a router
    peered with it and two learners through it, every worker logged in with the run's credentials
    from the shared run directory."""
    from pdo.wire.transport import free_tcp_ports

    env = os.environ | cluster
    port, node_port = free_tcp_ports(2)
    run_dir = tmp_path / "run"
    job_env = env | {"PDO": str(Path(sys.executable).parent / "pdo"), "PDO_PORT": str(port),
                     "PDO_NODE_PORT": str(node_port), "PDO_SET": "--set budget.env_steps_per_learner=512"}
    submitted = subprocess.run(
        ["sbatch", "--parsable", "--nodes=1", "--cpus-per-task=2", "--time=10", f"--output={tmp_path / 'job.log'}",
         str(ROOT / "deploy/slurm/pdo-run.sbatch"), str(ROOT / "configs/smoke/pdo-pendulum.yaml"), str(run_dir), "2"],
        capture_output=True, text=True, env=job_env, timeout=30)
    assert submitted.returncode == 0, submitted.stderr
    job = submitted.stdout.strip().split(";")[0]
    steps, deadline = set(), time.monotonic() + 300
    while _job_state(job, env) in ("PENDING", "RUNNING", "CONFIGURING", "COMPLETING", ""):
        steps |= _steps(job, env)
        assert time.monotonic() < deadline, (tmp_path / "job.log").read_text()[-3000:]
        time.sleep(0.5)
    log = (tmp_path / "job.log").read_text()
    print(f"job {job}: steps {sorted(steps)}, {_job_state(job, env)}\n{log}")  # the log, under pytest -s
    assert _job_state(job, env) == "COMPLETED", log[-3000:]
    assert {f"{job}.0", f"{job}.1"} <= steps, steps  # the coordinator's step and the workers' step
    assert f"pdo router: listening on tcp/127.0.0.1:{node_port}; peered with tcp/" in log
    assert sorted(line.split(" as ")[1].split(";")[0] for line in log.splitlines() if line.startswith("joined run")) \
        == ["learner 0", "learner 1"]
    assert Summary.load(run_dir).complete
    assert (run_dir / "learners" / "1" / "last.safetensors").exists()  # written in the shared run directory
    access_dir = run_dir / "access"
    assert access_dir.stat().st_mode & 0o777 == 0o700
    assert all(f.stat().st_mode & 0o077 == 0 for f in access_dir.iterdir())  # nothing world- or group-readable
    users = json.loads((access_dir / "credentials.json").read_text())["users"]
    assert {"router", "joiner"} <= set(users)
