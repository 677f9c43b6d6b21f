"""A real single-node Slurm cluster for the launcher's tests: Debian's slurm-wlm and munge, with a
munged on a private socket and slurmctld and slurmd on free ports, all under a temporary folder
(nothing in /etc is touched). Installed with apt-get where missing and this is root; otherwise the
test fails with the reason (it never passes without a cluster)."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from pdo.wire.transport import free_tcp_ports

DAEMONS = ("slurmctld", "slurmd", "munged", "mungekey", "sbatch")


def _sbin(name: str) -> str | None:
    return shutil.which(name) or next((str(p) for p in (Path("/usr/sbin") / name,) if p.exists()), None)


def ensure_packages() -> None:
    """slurm-wlm and munge from Debian's packages, installed now if missing (root only)."""
    if all(_sbin(name) for name in DAEMONS):
        return
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        pytest.fail("Slurm is not installed and cannot be here (needs root and apt-get): "
                    "apt-get install slurm-wlm munge")
    env = os.environ | {"DEBIAN_FRONTEND": "noninteractive"}
    install = ["apt-get", "install", "-y", "-qq", "slurm-wlm", "munge"]
    done = subprocess.run(install, capture_output=True, text=True, env=env)
    if done.returncode != 0:  # the package lists may be stale or absent on a fresh machine
        subprocess.run(["apt-get", "update", "-qq"], capture_output=True, text=True, env=env)
        done = subprocess.run(install, capture_output=True, text=True, env=env)
    if done.returncode != 0 or not all(_sbin(name) for name in DAEMONS):
        pytest.fail(f"apt-get install slurm-wlm munge failed: {(done.stderr or done.stdout).strip()[-500:]}")


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"the test cluster did not come up: {what}")
        time.sleep(0.3)


@contextlib.contextmanager
def single_node_cluster(root: Path) -> Iterator[dict[str, str]]:
    """Start the cluster under ``root``; yields the environment its clients need (SLURM_CONF)."""
    ensure_packages()
    node = socket.gethostname().split(".")[0]
    for sub in ("state", "spool", "log"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    key, sock = root / "munge.key", root / "munge.sock"
    subprocess.run([_sbin("mungekey"), "-c", "-f", "-k", str(key)], check=True, capture_output=True)
    key.chmod(0o600)
    munged = subprocess.Popen([_sbin("munged"), "-F", "--force", f"--socket={sock}", f"--key-file={key}",
                               f"--pid-file={root / 'munged.pid'}", f"--log-file={root / 'log' / 'munged.log'}",
                               f"--seed-file={root / 'munge.seed'}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT)
    ctld_port, slurmd_port = free_tcp_ports(2)
    memory_mb = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20 * 0.8)
    conf = root / "slurm.conf"
    conf.write_text("\n".join([
        "ClusterName=pdotest", f"SlurmctldHost={node}", "SlurmUser=root", "AuthType=auth/munge",
        f"AuthInfo=socket={sock}", f"StateSaveLocation={root / 'state'}", f"SlurmdSpoolDir={root / 'spool'}",
        f"SlurmctldPidFile={root / 'slurmctld.pid'}", f"SlurmdPidFile={root / 'slurmd.pid'}",
        f"SlurmctldLogFile={root / 'log' / 'slurmctld.log'}", f"SlurmdLogFile={root / 'log' / 'slurmd.log'}",
        f"SlurmctldPort={ctld_port}", f"SlurmdPort={slurmd_port}",
        # a container: no cgroups to track processes with, no accounting database
        "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none", "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none", "JobCompType=jobcomp/none", "MpiDefault=none",
        "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "ReturnToService=2",
        "SchedulerType=sched/backfill", "MinJobAge=3600",
        f"NodeName={node} CPUs={os.cpu_count()} RealMemory={memory_mb} State=UNKNOWN",
        "PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES", ""]))
    env = {"SLURM_CONF": str(conf)}
    daemons = []
    try:
        _wait(sock.exists, 10, f"munged ({root / 'log' / 'munged.log'})")
        for daemon in ("slurmctld", "slurmd"):
            daemons.append(subprocess.Popen([_sbin(daemon), "-D", "-f", str(conf)], stdout=subprocess.DEVNULL,
                                            stderr=subprocess.STDOUT, env=os.environ | env))

        def node_idle() -> bool:
            shown = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=os.environ | env)
            return shown.stdout.strip() == "idle"

        _wait(node_idle, 30, f"sinfo never showed the node idle (logs in {root / 'log'})")
        yield env
    finally:
        subprocess.run(["scancel", "-u", "root"], capture_output=True, env=os.environ | env)
        for process in [*reversed(daemons), munged]:
            process.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(10)
            if process.poll() is None:
                process.kill()
