"""deploy/: mutual TLS with the shipped Zenoh files, and a run whose workers live on another
(network-namespace) host and reach each other only through the router's endpoint."""

import csv
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from pdo.config import ZenohConfig
from pdo.wire.transport import open_client, open_router

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def test_mutual_tls_with_the_shipped_configs(tmp_path, monkeypatch):
    subprocess.run(["bash", str(ROOT / "deploy" / "make-certs.sh"), str(tmp_path / "certs"), "127.0.0.1"], check=True,
                   capture_output=True)
    monkeypatch.chdir(tmp_path)  # the JSON5 files name certs/ relative to the working directory
    files = ROOT / "deploy" / "zenoh"
    router = open_router(ZenohConfig(listen=["tls/127.0.0.1:17662"], config_file=files / "router.json5"))
    server = open_client(ZenohConfig(connect=["tls/127.0.0.1:17662"], config_file=files / "worker.json5"))
    client = open_client(ZenohConfig(connect=["tls/127.0.0.1:17662"], config_file=files / "worker.json5"))
    queryable = server.declare_queryable("pdo/tls/echo", lambda q: q.reply(q.key_expr, b"ok"))
    try:
        deadline = time.monotonic() + 20.0  # until the queryable's declaration has reached the client
        while not (answers := [r.ok.payload.to_bytes() for r in client.get("pdo/tls/echo", timeout=5) if r.ok]):
            assert time.monotonic() < deadline, "no answer over TLS"
            time.sleep(0.1)
        assert answers == [b"ok"]
        with pytest.raises(Exception, match="connect"):  # no client certificate: refused
            open_client(ZenohConfig(connect=["tls/127.0.0.1:17662"]))
    finally:
        queryable.undeclare()
        for session in (client, server, router):
            session.close()


def _netns_available() -> bool:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    name = f"pdoprobe{os.getpid()}"
    ok = subprocess.run(["ip", "netns", "add", name], capture_output=True).returncode == 0
    subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return ok


@pytest.mark.long  # 35 s: in `pytest -m long` (CI runs it), to keep the default suite under 10 minutes
@pytest.mark.skipif(not _netns_available(), reason="needs root and ip netns (iproute2)")
def test_workers_on_another_host_reach_each_other_only_through_the_router(tmp_path):
    tag = uuid.uuid4().hex[:6]
    router_ns, host_ns = f"pdor{tag}", f"pdoh{tag}"
    router_ip, host_ip = "10.213.7.1", "10.213.7.2"
    endpoint = f"tcp/{router_ip}:7447"

    def sh(*args):
        subprocess.run(args, check=True, capture_output=True)

    def in_ns(ns, *args, **kwargs):
        return subprocess.Popen(["ip", "netns", "exec", ns, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, **kwargs)

    try:
        sh("ip", "netns", "add", router_ns)
        sh("ip", "netns", "add", host_ns)
        sh("ip", "link", "add", f"vr{tag}", "type", "veth", "peer", "name", f"vh{tag}")
        sh("ip", "link", "set", f"vr{tag}", "netns", router_ns)
        sh("ip", "link", "set", f"vh{tag}", "netns", host_ns)
        for ns, dev, ip in ((router_ns, f"vr{tag}", router_ip), (host_ns, f"vh{tag}", host_ip)):
            sh("ip", "netns", "exec", ns, "ip", "addr", "add", f"{ip}/24", "dev", dev)
            sh("ip", "netns", "exec", ns, "ip", "link", "set", dev, "up")
            sh("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
        run = tmp_path / "router-host"
        coordinator = in_ns(router_ns, sys.executable, "-m", "pdo.cli", "run", str(SMOKE),
                            "--no-local-workers",
                            "--run-dir", str(run), f"--set=zenoh.listen=[{endpoint}]", "--set=run_id=netns",
                            "--set=budget.env_steps_per_learner=1024")
        # no waiting: workers retry until the router and coordinator are up, and two learners
        # asking at once get different indices
        workers = [in_ns(host_ns, sys.executable, "-c", "from pdo.cli.app import worker; worker()",
                         "--connect", endpoint, "--role", role, "--run-dir", str(tmp_path / f"worker-host-{role}-{i}"))
                   for i, role in enumerate(("archive", "learner", "learner", "diversifier"))]
        output, _ = coordinator.communicate(timeout=240)
        assert coordinator.returncode == 0, output
        for worker in workers:
            text, _ = worker.communicate(timeout=120)
            assert worker.returncode == 0, text
        with open(run / "events.csv") as handle:
            joins = [(e["role"], e["index"]) for e in csv.DictReader(handle) if e["event"] == "join"]
        assert sorted(joins) == [("archive", "0"), ("diversifier", "0"), ("learner", "0"), ("learner", "1")]
        assert "num_elites" in output and "finished" in output
        archive_dir = next(tmp_path.glob("worker-host-archive-*/archive"))
        assert (archive_dir / "archive.pdoa").exists()
    finally:
        for ns in (router_ns, host_ns):
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout.split()
            for pid in pids:
                subprocess.run(["kill", "-9", pid], capture_output=True)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
