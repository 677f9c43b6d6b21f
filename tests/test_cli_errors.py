"""Client errors that say what to do (issue 28, item 2): one line naming the cause and the flag."""

import io
import subprocess
import sys
from pathlib import Path

from rich.console import Console

from pdo.config_loader import load_config
from pdo.coordinator.run import Coordinator

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def _pdo(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdo.coordinator.cli", *argv], capture_output=True, text=True,
                          timeout=60)


def test_status_without_credentials_names_the_acl_and_the_flags(tmp_path, free_port):
    """The reproduced defect: `pdo status --connect` without --run-dir printed zenoh's "Unable to connect
    to any of [...]!" and a source location in zenoh's build, while the router was up."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=errors"])
    coordinator = Coordinator(config, tmp_path, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    try:
        done = _pdo("status", "--connect", f"tcp/127.0.0.1:{free_port}")
    finally:
        coordinator.close()
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0 and len(lines) == 1, done.stderr
    assert lines[0] == ("pdo status: no PDO coordinator answered on this router (a run with an ACL answers only "
                        "logged-in clients: pass --run-dir RUN_DIR, for its access/credentials.json, or "
                        "--credentials FILE)"), lines[0]
    assert ".rs:" not in lines[0]


def test_status_with_no_router_says_nothing_listens(free_port):
    done = _pdo("status", "--connect", f"tcp/127.0.0.1:{free_port}")
    assert done.returncode != 0
    assert done.stderr.strip() == (f"pdo status: no router listens at tcp/127.0.0.1:{free_port}: is the run up? "
                                   "(`pdo run` starts its router; check the host and port)")
