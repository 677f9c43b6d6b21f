"""One CSV file of a run, appended across restarts, and optionally TensorBoard scalars keyed by env steps."""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

log = logging.getLogger(__name__)
#: after a TensorBoard write failed (a full disk), seconds before a fresh event file is tried
TB_RETRY_S = 30.0


class RunLog:
    """Rows of ``path``: the header is written once; a restarted process appends under the header its
    file was started with (extra keys are dropped, missing ones left empty).

    ``scalars`` names the columns that also go to TensorBoard (under ``tb_prefix/``) at the row's
    ``step``; ``tensorboard_dir`` None writes none. Every row goes to the file in one unbuffered
    write, so a killed process loses nothing it logged. A row that cannot be written (a full disk)
    is counted in ``dropped`` and logged, and what part of it was written is cut off again (no torn
    row); it never raises: no log line is worth a process. ``error`` names the latest failure until
    a row is written again. TensorBoard scalars that cannot be written are dropped the same way
    (``tb_dropped``), and a fresh event file is tried ``TB_RETRY_S`` later."""

    def __init__(self, path: Path, fields: Iterable[str], tensorboard_dir: Path | None = None,
                 scalars: Iterable[str] = (), tb_prefix: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fields = tuple(fields)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        if not fresh:
            with self.path.open(newline="") as handle:
                fields = tuple(next(csv.reader(handle), fields))
        self.fields = fields
        self.dropped = self.tb_dropped = 0
        self.error: str | None = None
        self._handle = self.path.open("ab", buffering=0)
        self._text = io.StringIO()
        self._writer = csv.DictWriter(self._text, fieldnames=fields, extrasaction="ignore", restval="")
        if fresh:
            self._writer.writeheader()
            self._append()
        self._scalars, self._prefix = tuple(scalars), tb_prefix
        self._tb_dir, self._tb, self._tb_retry_at = tensorboard_dir, None, 0.0
        self._open_tb()

    def _append(self) -> None:
        data = self._text.getvalue().encode()
        self._text.seek(0)
        self._text.truncate()
        fd, start = self._handle.fileno(), None
        try:
            start = os.fstat(fd).st_size
            view = memoryview(data)
            while view:  # a raw write may take only part of the row (a disk filling up)
                view = view[os.write(fd, view):]
        except OSError as exc:
            if start is not None:  # the part written, cut off: the next row starts on a line of its own
                with contextlib.suppress(OSError):
                    os.ftruncate(fd, start)
            self.dropped += 1
            self.error = f"cannot write {self.path.name}: {exc}"
            if self.dropped in (1, 10) or self.dropped % 1000 == 0:
                log.warning("%s: %d row(s) not written so far (%s)", self.path, self.dropped, exc)
            return
        self.error = None

    def _open_tb(self) -> None:
        if self._tb_dir is None:
            return
        from pdo.records.tb_scalars import ScalarWriter

        try:
            self._tb = ScalarWriter(self._tb_dir)
        except OSError as exc:
            self._tb_failed(exc)

    def _tb_failed(self, exc: OSError) -> None:
        """The event file's writer is broken for good once a write failed (its thread is gone): drop it."""
        self.tb_dropped += 1
        if self.tb_dropped in (1, 10) or self.tb_dropped % 1000 == 0:
            log.warning("%s: %d TensorBoard write(s) failed so far (%s)", self._tb_dir, self.tb_dropped, exc)
        tb, self._tb = self._tb, None
        if tb is not None:
            with contextlib.suppress(OSError):
                tb.close()
        self._tb_retry_at = time.monotonic() + TB_RETRY_S

    def _tb_write(self, method: str, *args) -> None:
        """One ``ScalarWriter`` call; a broken writer is retried ``TB_RETRY_S`` after it failed."""
        if self._tb is None and self._tb_dir is not None and time.monotonic() >= self._tb_retry_at:
            self._open_tb()
        if self._tb is None:
            return
        try:
            getattr(self._tb, method)(*args)
        except OSError as exc:
            self._tb_failed(exc)

    def _scalar(self, tag: str, value: float, step: int) -> None:
        self._tb_write("add_scalar", tag, value, step)

    def write(self, row: Mapping[str, object], step: int | None = None) -> None:
        self._writer.writerow({key: "" if value is None else value for key, value in row.items()})
        self._append()
        if self._tb_dir is not None and step is not None:
            for name in self._scalars:
                value = row.get(name)
                if isinstance(value, (int, float)) and math.isfinite(value):
                    self._scalar(f"{self._prefix}/{name}" if self._prefix else name, value, step)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """TensorBoard only (diagnostics that have no CSV column)."""
        if self._tb_dir is not None:
            for name, value in values.items():
                if math.isfinite(value):
                    self._scalar(name, value, step)

    def image(self, tag: str, png: bytes, height: int, width: int, step: int) -> None:
        """TensorBoard only: an encoded PNG at ``step``, dropped like a scalar when it cannot be written."""
        if self._tb_dir is not None:
            self._tb_write("add_image", tag, png, height, width, step)

    def close(self) -> None:
        self._handle.close()
        if self._tb is not None:
            with contextlib.suppress(OSError):  # the last flush, on a full disk
                self._tb.close()


def read_rows(path: Path) -> list[dict[str, str]]:
    """Every row of a RunLog file as a dict (empty list when there is no file)."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))
