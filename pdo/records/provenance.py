"""Where a run's code came from: the git revision of the source tree, for ``summary.json``."""

from __future__ import annotations

import subprocess
from pathlib import Path

#: the source tree this module runs from: pdo/records/provenance.py -> the checkout's root
CHECKOUT = Path(__file__).resolve().parents[2]


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10,
                          check=True).stdout.strip()


def source_revision(root: Path | None = None) -> str:
    """The git commit of the source tree that ran (``root``: this checkout), with ``-dirty`` when
    tracked files differ from it; "" where it is not a git checkout (an installed wheel) or git is
    missing."""
    root = CHECKOUT if root is None else Path(root)
    try:
        if Path(_git(root, "rev-parse", "--show-toplevel")).resolve() != root.resolve():
            return ""  # root is inside some other repository, not a checkout of its own
        revision = _git(root, "rev-parse", "HEAD")
        return revision + ("-dirty" if _git(root, "status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return ""
