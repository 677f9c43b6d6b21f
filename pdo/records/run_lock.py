"""One coordinator and one archive per run directory: an exclusive ``flock`` held while they live.

The kernel drops the lock when its holder dies, SIGKILL included, so a killed run can be resumed
at once, while a second coordinator (or a second archive, from a quick restart whose old archive
is still draining) is refused with a clear reason instead of writing the same journal.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path


class RunDirLocked(RuntimeError):
    """Another live process holds this run directory's lock."""


class RunLock:
    def __init__(self, path: Path, what: str, wait_s: float = 0.0) -> None:
        """Take ``path``'s lock for ``what`` (e.g. "coordinator"), waiting up to ``wait_s``."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "unknown"
                    os.close(self._fd)
                    raise RunDirLocked(f"another {what} (pid {holder}) is using {self.path.parent}; "
                                       "stop it first, or wait for it to finish") from None
                time.sleep(0.2)
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, str(os.getpid()).encode(), 0)  # who holds it, for the refusal above

    def release(self) -> None:
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1
