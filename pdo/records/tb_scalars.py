"""TensorBoard scalars and images without torch: tensorboard's own event-file writer.

``torch.utils.tensorboard`` imports torch (about 2.5 s of CPU at each process start); the
coordinator and the archive need no torch otherwise, and this writes the same event files
(``file_version`` brain.Event:2, one ``simple_value`` per scalar, one encoded PNG per image) that
TensorBoard reads.
"""

from __future__ import annotations

import time
from pathlib import Path


class ScalarWriter:
    def __init__(self, logdir: str | Path, flush_secs: float = 10.0) -> None:
        from tensorboard.compat.proto.event_pb2 import Event
        from tensorboard.compat.proto.summary_pb2 import Summary
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        Path(logdir).mkdir(parents=True, exist_ok=True)
        self._event, self._summary = Event, Summary
        self._writer = EventFileWriter(str(logdir), flush_secs=flush_secs)

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        summary = self._summary(value=[self._summary.Value(tag=tag, simple_value=float(value))])
        self._writer.add_event(self._event(wall_time=time.time(), step=int(step), summary=summary))

    def add_image(self, tag: str, png: bytes, height: int, width: int, step: int) -> None:
        """An encoded RGB PNG (the Images tab), as ``SummaryWriter.add_image`` writes it."""
        image = self._summary.Image(height=int(height), width=int(width), colorspace=3, encoded_image_string=png)
        summary = self._summary(value=[self._summary.Value(tag=tag, image=image)])
        self._writer.add_event(self._event(wall_time=time.time(), step=int(step), summary=summary))

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()
