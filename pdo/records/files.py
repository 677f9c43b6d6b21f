"""File helpers shared by the roles: atomic replacement of a file (archives, checkpoints), paths as
generated files show them."""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile

_CHUNK_BYTES = 8 * 1024 * 1024
#: at the end of a run, how long a learner that holds evaluated agents in memory (a full disk) waits for
#: the disk or the archive to take them, and the coordinator for such learners before it stops them
DISK_WAIT_S = 600.0


def shown_path(path: str | os.PathLike[str], start: str | os.PathLike[str] | None = None) -> str:
    """``path`` relative to ``start`` (default: the working directory, where the user stands), as every
    generated file writes it (a report's commands, ``reproduce.yaml``, ``summary.json``): pasted on
    another machine or in a moved checkout, an absolute path of this one names nothing (issue 28)."""
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(start or os.curdir))
    except ValueError:  # another drive (Windows): no relative path exists
        return os.path.abspath(path)


def _write_all(fd: int, data: bytes | memoryview) -> None:
    """Write every byte of ``data`` to ``fd`` in chunks (``os.write`` may write less)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view[:_CHUNK_BYTES])
        view = view[written:]


def _fsync_directory(directory: str) -> None:
    # Makes the rename itself durable; directories cannot be opened for fsync on Windows.
    if os.name == "nt":  # pragma: no cover
        return
    fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Replace ``path`` with ``data`` so that readers see the old or the new file, never a mix.

    Temp file ``.<name>.<random>.tmp`` in the same directory (so ``os.replace`` is an atomic
    rename on one filesystem), written, fsynced, renamed onto ``path``, then the directory is
    fsynced. On any exception the temp file is removed and ``path`` is untouched. A process
    killed mid-write can leave a stale temp file behind, never a damaged ``path``.
    """
    target = os.path.abspath(os.fspath(path))
    directory, name = os.path.split(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    try:
        try:
            # mkstemp creates 0600; keep the replaced file's mode, else the usual 0644.
            mode = stat.S_IMODE(os.stat(target).st_mode) if os.path.exists(target) else 0o644
            os.fchmod(fd, mode)
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_directory(directory)
