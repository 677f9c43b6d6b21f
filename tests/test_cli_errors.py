"""Client errors that say what to do (issue 28, item 2): one line on stderr naming the cause and the
flag, exit status 2. Real coordinators on 127.0.0.1, serving as their run loop does."""

import io
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console

from pdo.config.loader import load_config
from pdo.coordinator.run import Coordinator

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
NEEDS_LOGIN = ("pdo status: the router at {endpoint} refused a session without credentials: the run has an ACL; "
               "pass --run-dir RUN_DIR (its access/credentials.json) or --credentials FILE")


def _pdo(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdo.cli", *argv], capture_output=True, text=True,
                          timeout=60)


@pytest.fixture
def acl_run(tmp_path, free_port, serve_queries):
    """A run whose workers all start on this host, so its router enforces the generated ACL (pdo/wire/access.py);
    its queries answered from a thread, as the coordinator's run loop answers them between rounds."""
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=errors"])
    coordinator = Coordinator(config, tmp_path / "run", console=Console(file=io.StringIO()))
    assert (tmp_path / "run" / "access" / "credentials.json").exists()  # the ACL is on
    stop = serve_queries(coordinator)
    yield f"tcp/127.0.0.1:{free_port}", tmp_path / "run"
    stop()
    coordinator.close()


def test_status_without_credentials_names_the_acl_and_the_flags(acl_run):
    """The reproduced defect: `pdo status --connect` without --run-dir printed zenoh's "Unable to connect
    to any of [...]!" and a source location in zenoh's build, while the router was up."""
    endpoint, run_dir = acl_run
    anonymous = _pdo("status", "--connect", endpoint)
    assert (anonymous.returncode, anonymous.stderr.strip()) == (2, NEEDS_LOGIN.format(endpoint=endpoint))
    logged_in = _pdo("status", "--connect", endpoint, "--run-dir", str(run_dir))
    assert logged_in.returncode == 0 and "run errors" in logged_in.stdout, logged_in.stderr  # the hint works


def test_each_client_error_exits_2_and_names_what_to_pass(acl_run, tmp_path, free_port):
    endpoint, run_dir = acl_run
    done = {"unknown run id": _pdo("status", "--connect", endpoint, "--run-id", "nope", "--run-dir", str(run_dir)),
            "not a run directory": _pdo("status", "--connect", endpoint, "--run-dir", str(tmp_path)),
            "no config file": _pdo("run", str(tmp_path / "nofile.yaml")),
            "no router": _pdo("status", "--connect", f"tcp/127.0.0.1:{free_port + 1}")}
    expected = {
        "unknown run id": "pdo status: no run 'nope' answers on this router (runs that answer: errors); pass one "
                          "of them to --run-id, or no --run-id for the first",
        "not a run directory": f"pdo status: {tmp_path} is not a run directory (no config.yaml): pass the folder "
                               "`pdo run` wrote (its --run-dir), or --credentials FILE",
        "no config file": f"pdo run: {tmp_path / 'nofile.yaml'}: cannot read config (No such file or directory)",
        "no router": f"pdo status: no router listens at tcp/127.0.0.1:{free_port + 1}: is the run up? "
                     "(`pdo run` starts its router; check the host and port)",
    }
    for case, result in done.items():
        assert (result.returncode, result.stderr.strip()) == (2, expected[case]), (case, result.stderr)
