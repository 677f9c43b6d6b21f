"""The built wheel holds the whole package: every module of pdo/ and of each role folder."""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
PACKAGE_DIR: dict[str, str] = SETUPTOOLS["package-dir"]


def _modules(folder: str) -> list[Path]:
    return sorted(p for p in (ROOT / folder).rglob("*.py") if "__pycache__" not in p.parts)


def _wheel_path(package: str, folder: str, module: Path) -> str:
    """Where a source module lands in the wheel: ``pdo.envs`` -> ``envs/`` gives ``pdo/envs/...``."""
    return "/".join([*package.split("."), *module.relative_to(ROOT / folder).parts])


EXPECTED = {_wheel_path(pkg, folder, m) for pkg, folder in PACKAGE_DIR.items() for m in _modules(folder)}


def test_the_package_list_names_every_folder_that_holds_modules():
    """Fast guard for the explicit list in pyproject.toml (setuptools' find cannot remap the roots)."""
    found = {".".join([pkg, *(m.parent.relative_to(ROOT / folder).parts)])
             for pkg, folder in PACKAGE_DIR.items() for m in _modules(folder)}
    assert "pdo.envs.dogfight" in found
    assert found == set(SETUPTOOLS["packages"])


def test_the_wheel_holds_every_module_and_entry_point(tmp_path):
    # build from a copy: an in-tree build reuses build/lib, whose stale files would leak into the wheel
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in set(PACKAGE_DIR.values()):
        shutil.copytree(ROOT / folder, src / folder, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(src)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    (wheel,) = (tmp_path / "dist").glob("pdo-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert len(EXPECTED) > 50 and "pdo/envs/dogfight/env.py" in EXPECTED
    assert sorted(EXPECTED - names) == []
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    for target in scripts.values():
        module = target.split(":")[0]
        assert f"{module.replace('.', '/')}.py" in names, target
