"""Workers that share the run directory (a Slurm job's, deploy/slurm/): the coordinator issues the
run's users to them too, a host's ``pdo router --shared-run-dir`` logs in at the coordinator's router
as the run's ``router`` user and admits only clients that log in with one of the run's users."""

import io
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from rich.console import Console

from pdo.config import ZenohConfig
from pdo.config.loader import load_config
from pdo.coordinator.run import Coordinator
from pdo.records.run_dir import RunDir
from pdo.wire import access
from pdo.wire.keys import RunKeys
from pdo.wire.transport import free_tcp_ports, open_client, request_json

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def test_the_relays_may_join_or_relay_and_nothing_else():
    config = load_config(SMOKE)
    keys = RunKeys(config.run_id)
    joiner = access.grants(config, access.Identity("joiner"))
    assert {(g.flow, g.message, g.key) for g in joiner} == {
        ("ingress", "query", "pdo/*/coordinator/status"), ("egress", "reply", keys.coordinator_status),
        ("ingress", "query", keys.coordinator_join), ("egress", "reply", keys.coordinator_join)}
    router = access.grants(config, access.Identity("router"))
    assert {g.key for g in router} == {f"{keys.prefix}/**", "pdo/*/coordinator/status"}  # this run's keys only
    assert "router" not in access.credentials(config)["users"]  # issued only where workers share the folder
    assert {"router", "joiner"} <= set(access.credentials(config, relays=True)["users"])


@pytest.fixture
def shared_run(tmp_path, serve_queries):
    port, node_port = free_tcp_ports(2)
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{port}]", "run_id=shared"])
    coordinator = Coordinator(config, tmp_path / "run", local_learners=False, shared_run_dir=True,
                              console=Console(file=io.StringIO()))
    stop = serve_queries(coordinator)
    yield port, node_port, tmp_path / "run"
    stop()
    coordinator.close()


def _router(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pdo.cli", "router", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _status_through(node_port: int, login) -> dict | None:
    try:
        session = open_client(ZenohConfig(), [f"tcp/127.0.0.1:{node_port}"], login)
    except zenoh.ZError:
        return None
    try:
        deadline = time.monotonic() + 20
        while True:  # until the routers have exchanged the coordinator's queryable
            try:
                return request_json(session, RunKeys("shared").coordinator_status, timeout=2.0)
            except Exception:
                if time.monotonic() > deadline:
                    raise
    finally:
        session.close()


def test_a_hosts_router_logs_in_with_the_shared_credentials_and_admits_only_the_runs_users(shared_run):
    port, node_port, run_dir = shared_run
    users = json.loads(RunDir(run_dir).credentials.read_text())["users"]
    router = _router("--listen", f"tcp/127.0.0.1:{node_port}", "--connect", f"tcp/127.0.0.1:{port}",
                     "--shared-run-dir", str(run_dir))
    try:
        assert "listening on" in router.stdout.readline()
        assert _status_through(node_port, ("viewer", users["viewer"]))["run_id"] == "shared"
        assert _status_through(node_port, None) is None  # no login: refused at the host's router
        assert _status_through(node_port, ("viewer", "not-the-password")) is None
    finally:
        router.terminate()
        router.wait(10)


def test_a_router_without_the_runs_credentials_cannot_peer(shared_run):
    port, node_port, run_dir = shared_run
    users = json.loads(RunDir(run_dir).credentials.read_text())["users"]
    router = _router("--listen", f"tcp/127.0.0.1:{node_port}", "--connect", f"tcp/127.0.0.1:{port}")
    try:
        assert "listening on" in router.stdout.readline()
        session = open_client(ZenohConfig(), [f"tcp/127.0.0.1:{node_port}"], None)
        try:  # the router runs, but the coordinator's refused its link: nothing of the run behind it
            with pytest.raises(Exception, match=r"no valid reply|Timeout|no reply"):
                request_json(session, RunKeys("shared").coordinator_status, timeout=3.0)
        finally:
            session.close()
    finally:
        router.terminate()
        router.wait(10)
    assert users  # the run's own users were issued all the same
