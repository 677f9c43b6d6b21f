"""The package layout: role folders import under the pdo namespace; pure modules use no transport."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHELLS = {"service.py", "worker.py", "run.py", "serial.py", "cli.py", "supervisor.py", "train.py", "replay.py",
          "lockstep_hub.py", "experiment.py", "router.py", "slurm_launcher.py", "worker_command.py"}
PURE_FILES = [
    *(ROOT / "pdo" / f for f in ("config.py", "config_loader.py", "diversity.py", "nets.py", "codec.py",
                                  "protocol.py", "keys.py", "files.py", "plots.py", "lockstep.py", "bandits.py",
                                  "joint_diversity.py", "experiment.py", "summary.py",
                                  "wire_tensor.py")),
    *(p for folder in ("archive_service", "learner", "diversifier", "coordinator", "envs", "envs/dogfight")
      for p in sorted((ROOT / folder).glob("*.py")) if p.name not in SHELLS),
]
TRANSPORT = {"zenoh", "subprocess", "multiprocessing", "signal", "socket", "threading"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_pure_modules_import_no_transport_or_processes():
    assert len(PURE_FILES) > 30
    offenders = {p.name: _imports(p) & TRANSPORT for p in PURE_FILES if _imports(p) & TRANSPORT}
    assert offenders == {}


def _run(code: str, cwd: Path) -> str:
    command = [sys.executable, "-c", code]
    result = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_role_packages_import_from_any_directory_without_loading_zenoh(tmp_path):
    code = (
        "import sys, pdo, pdo.learner, pdo.diversifier, pdo.archive_service, pdo.coordinator, pdo.envs\n"
        "import pdo.diversity, pdo.protocol, pdo.config_loader\n"
        "print(pdo.learner.__name__, 'zenoh' in sys.modules)"
    )
    assert _run(code, tmp_path).strip() == "pdo.learner False"
