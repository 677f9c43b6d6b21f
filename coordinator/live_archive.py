"""The archive live: the coordinator draws it each round (``pdo/records/archive_image.py``) into the run's
TensorBoard log (the Images tab, tag ``archive/heatmap`` for a grid, ``archive/fitness`` for a
priority queue, at the ``archive/*`` scalars' step: the slowest learner's env steps) and into
``RUN_DIR/archive-live.png``, which ``pdo status`` names. Both runners use it.

One picture costs one Agg draw and a PNG encode: about 0.15-0.27 s of CPU on the 2-core machine
(0.7-1.2 s of wall time there while two training runs held both cores). So that a slow host
never spends much of a round on pictures, the next one waits at least ``COST_FACTOR`` times as
long as the last took (images get at most a tenth of the coordinator's time; rounds of real runs
are further apart, so each gets one), and the run's end always draws the final archive.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pdo.records.archive_image import archive_picture, png_bytes
from pdo.records.files import atomic_write_bytes
from pdo.records.run_dir import ARCHIVE_LIVE_PNG, RunDir
from pdo.records.runlog import RunLog
from pdo.wire.bus import TransportError
from pdo.wire.protocol import ArchiveImageInfo

log = logging.getLogger(__name__)
COST_FACTOR = 10.0
#: after a listing or a picture that failed, seconds before the next try
RETRY_S = 10.0


def heading(round_number: int, env_steps: int) -> str:
    return f"round {round_number}, {env_steps} env steps per learner"


class LiveArchive:
    """The latest picture of the archive; ``info`` is what the coordinator's status reports."""

    def __init__(self, run_dir: Path, metrics: RunLog) -> None:
        self.path, self.metrics = RunDir(run_dir).archive_live_png, metrics
        self.info: ArchiveImageInfo | None = None
        self.seconds: float | None = None  # what the latest picture took, drawn and written
        self._round, self._drawn_at, self._retry_at, self._shown, self._failures = 0, 0.0, 0.0, None, 0

    def update(self, round_number: int, env_steps: int, listing: Callable[[], Any]) -> None:
        """Draw round ``round_number``'s archive if it is new and the last picture's cost allows."""
        now = time.monotonic()
        if round_number <= self._round or now < self._retry_at or (
                self.seconds is not None and now < self._drawn_at + COST_FACTOR * self.seconds):
            return
        try:
            elites = listing()
        except TransportError as exc:
            self._failed(f"no elite listing from the archive: {exc}")
            return
        self.draw(elites, round_number, env_steps)

    def final(self, listing: Any, round_number: int, env_steps: int) -> None:
        """At the end: the archive as the run leaves it, at the last env steps (the scalars' last step),
        unless the latest picture already shows just that."""
        if listing is None:
            return
        if self.info is None or self.info.env_steps != env_steps or _elite_ids(listing) != self._shown:
            self.draw(listing, round_number, env_steps)

    def draw(self, listing: Any, round_number: int, env_steps: int) -> None:
        started = time.monotonic()
        self._round = round_number
        try:
            picture = archive_picture(listing, heading(round_number, env_steps))
            png = png_bytes(picture.pixels)
        except Exception as exc:  # a picture is never worth the run
            self._failed(f"archive picture not drawn: {exc!r}")
            return
        height, width = picture.pixels.shape[:2]
        self.metrics.image(picture.tag, png, height, width, env_steps)
        try:
            atomic_write_bytes(self.path, png)
        except OSError as exc:  # a full disk: TensorBoard's copy may still have gone out
            self._failed(f"{self.path.name} not written: {exc}")
            return
        self.info = ArchiveImageInfo(path=ARCHIVE_LIVE_PNG, round=round_number, env_steps=env_steps)
        self._shown = _elite_ids(listing)
        self._drawn_at = time.monotonic()
        self.seconds = self._drawn_at - started
        self._failures = 0

    def _failed(self, message: str) -> None:
        self._failures += 1
        if self._failures in (1, 10) or self._failures % 100 == 0:
            log.warning("%s (%d time(s) in a row)", message, self._failures)
        self._retry_at = time.monotonic() + RETRY_S


def _elite_ids(listing: Any) -> tuple:
    plain = listing.model_dump() if hasattr(listing, "model_dump") else listing
    return tuple(sorted((e.get("id"), e.get("fitness")) for e in plain.get("elites", ())))
