"""The Slurm launcher against a real single-node cluster (tests/slurm_cluster.py): an experiment of
two tiny runs through ``pdo experiment --launcher slurm`` to the end, and again with nothing to do."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from slurm_cluster import single_node_cluster  # tests/ is on sys.path (pytest rootdir)

from pdo.summary import Summary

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
    command = [sys.executable, "-m", "pdo.coordinator.experiment", str(tmp_path / "spec.yaml"), "--out", str(out),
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
