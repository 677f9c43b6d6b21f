"""The package layout: role folders import under the pdo namespace; pure modules use no transport;
the import-linter contracts of pyproject.toml (the layers) hold."""

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHELLS = {"service.py", "worker.py", "run.py", "serial.py", "supervisor.py", "replay.py",
          "lockstep_hub.py"}
PURE_FILES = [
    *(p for folder in ("config", "algorithms", "agent", "reports")
      for p in sorted((ROOT / "pdo" / folder).glob("*.py"))),
    *(ROOT / "pdo" / "records" / f for f in ("files.py", "plots.py", "summary.py", "run_dir.py")),
    *(ROOT / "pdo" / "wire" / f for f in ("codec.py", "protocol.py", "keys.py", "wire_tensor.py")),
    ROOT / "pdo" / "experiments" / "spec.py",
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
        "import pdo.algorithms.diversity, pdo.wire.protocol, pdo.config.loader\n"
        "import pdo.coordinator.serial  # serial mode moves no bytes: no Zenoh in its process\n"
        "print(pdo.learner.__name__, 'zenoh' in sys.modules)"
    )
    assert _run(code, tmp_path).strip() == "pdo.learner False"


PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
LINT = ("import sys\nfrom importlinter.cli import lint_imports\n"
        "sys.exit(lint_imports(config_filename=sys.argv[1], no_cache=True))")


def _installed_tree(tmp_path: Path) -> Path:
    """The pdo package laid out as an install lays it out, role folders inside it (symlinks): grimp
    finds a package's modules in its folder, and the editable install maps pdo.learner from ./learner."""
    tree = tmp_path / "tree"
    (tree / "pdo").mkdir(parents=True)
    for path in (ROOT / "pdo").iterdir():
        (tree / "pdo" / path.name).symlink_to(path)
    for package, folder in PYPROJECT["tool"]["setuptools"]["package-dir"].items():
        if package != "pdo":
            (tree / package.replace(".", "/")).symlink_to(ROOT / folder)
    return tree


def test_the_import_contracts_hold(tmp_path):
    """lint-imports on pyproject.toml's contracts: one-way imports between the layers."""
    tree = _installed_tree(tmp_path)
    result = subprocess.run([sys.executable, "-c", LINT, str(ROOT / "pyproject.toml")], cwd=tmp_path,
                            env=os.environ | {"PYTHONPATH": str(tree)}, capture_output=True, text=True, timeout=300)
    contracts = PYPROJECT["tool"]["importlinter"]["contracts"]
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert f"Contracts: {len(contracts)} kept, 0 broken." in result.stdout


def test_the_core_contract_covers_every_layer_and_pdo_has_no_flat_modules_but_its_api():
    """pdo/ is layers (subpackages), each under the core's contract; a module added flat to pdo/ fails here."""
    core = next(c for c in PYPROJECT["tool"]["importlinter"]["contracts"] if c["name"].startswith("The core"))
    above = {"pdo.agent", "pdo.cli", "pdo.experiments", "pdo.reports"}  # each under contracts of its own
    layers = {f"pdo.{p.parent.name}" for p in (ROOT / "pdo").glob("*/__init__.py")} - above
    assert set(core["source_modules"]) == layers
    assert {p.stem for p in (ROOT / "pdo").glob("*.py")} == {"__init__", "api"}
