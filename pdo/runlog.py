"""One CSV file of a run, appended across restarts, and optionally TensorBoard scalars keyed by env steps."""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Iterable, Mapping
from pathlib import Path

log = logging.getLogger(__name__)


class RunLog:
    """Rows of ``path``: the header is written once; a restarted process appends under the header its
    file was started with (extra keys are dropped, missing ones left empty).

    ``scalars`` names the columns that also go to TensorBoard (under ``tb_prefix/``) at the row's
    ``step``; ``tensorboard_dir`` None writes none. Every row goes to the file in one unbuffered
    write, so a killed process loses nothing it logged. A row that cannot be written (a full disk)
    is counted in ``dropped`` and logged; it never raises: no log line is worth a process."""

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
        self.dropped = 0
        self._handle = self.path.open("ab", buffering=0)
        self._text = io.StringIO()
        self._writer = csv.DictWriter(self._text, fieldnames=fields, extrasaction="ignore", restval="")
        if fresh:
            self._writer.writeheader()
            self._append()
        self._scalars, self._prefix = tuple(scalars), tb_prefix
        self._tb = None
        if tensorboard_dir is not None:
            from .tb_scalars import ScalarWriter

            self._tb = ScalarWriter(tensorboard_dir)

    def _append(self) -> None:
        data = self._text.getvalue().encode()
        self._text.seek(0)
        self._text.truncate()
        try:
            self._handle.write(data)
        except OSError as exc:
            self.dropped += 1
            if self.dropped in (1, 10) or self.dropped % 1000 == 0:
                log.warning("%s: %d row(s) not written so far (%s)", self.path, self.dropped, exc)

    def write(self, row: Mapping[str, object], step: int | None = None) -> None:
        self._writer.writerow({key: "" if value is None else value for key, value in row.items()})
        self._append()
        if self._tb is not None and step is not None:
            for name in self._scalars:
                value = row.get(name)
                if isinstance(value, (int, float)) and math.isfinite(value):
                    self._tb.add_scalar(f"{self._prefix}/{name}" if self._prefix else name, value, step)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """TensorBoard only (diagnostics that have no CSV column)."""
        if self._tb is not None:
            for name, value in values.items():
                if math.isfinite(value):
                    self._tb.add_scalar(name, value, step)

    def close(self) -> None:
        self._handle.close()
        if self._tb is not None:
            self._tb.close()


def read_rows(path: Path) -> list[dict[str, str]]:
    """Every row of a RunLog file as a dict (empty list when there is no file)."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))
