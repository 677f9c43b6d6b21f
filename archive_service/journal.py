"""Write-ahead journal of accepted elites, so an acknowledged insertion survives a crash.

Records are flushed and fsynced before the archive acknowledges the submission. A snapshot of
the whole archive makes the journal redundant, so it is truncated after every snapshot. Bodies
are msgpack documents (the codec's encoding, never pickle).

Record layout (version 2, little-endian)::

    magic  b"\\x89PDJ"   4 bytes
    version 2            1 byte
    length               4 bytes   length of the body
    body_crc             4 bytes   CRC32 of the body
    head_crc             4 bytes   CRC32 of the 13 bytes above
    body                 length bytes

CRC32 (zlib) because the threat is accidental damage (a crash mid-append, a flipped bit), not
tampering, which no unkeyed checksum stops: it catches every error burst of up to 32 bits at
any record length, misses other damage with odds of 2**-32 per record, costs 4 bytes and runs
at memory speed. The header has its own CRC so that a damaged length is told apart from a torn
tail, and the magic plus that CRC let the reader resynchronise after a damaged record: it scans
for the next offset holding a valid header and body, so one bad record loses only itself.

Layout version 1 (4-byte length + body, no magic, no checksum) is still read, as it always was:
up to the first record that cannot be read. A file is of version 2 when it starts with the
magic; read as a version-1 length the magic is 1.2 GiB, over the codec's 1 GiB message limit,
so no readable version-1 file starts with it.

Recovery (:meth:`Journal.recover`, run before every append) keeps what was acknowledged:

* a torn tail (an incomplete last record: a crash mid-append, never acknowledged, or a record
  cut short on disk after its fsync, which may have been) is cut off, so new records never land
  behind bytes the reader cannot pass;
* a damaged record (checksum mismatch, undecodable body) is reported with its byte offset, the
  original file is copied to ``<journal>.corrupt-<unix time>`` and the journal rewritten
  without it; every later good record is kept;
* a version-1 file is rewritten in version 2 (bytes after its last readable record, which that
  layout cannot tell apart from a torn tail, are kept in a quarantine copy).
"""

from __future__ import annotations

import logging
import os
import shutil
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pdo.records.files import atomic_write_bytes
from pdo.wire.codec import CodecError, decode_value, encode_value, pack, unpack

log = logging.getLogger(__name__)

MAGIC = b"\x89PDJ"
VERSION = 2
_FIELDS = struct.Struct("<4sBII")  # magic, version, body length, body CRC32
_CRC = struct.Struct("<I")
HEADER_SIZE = _FIELDS.size + _CRC.size
_LEGACY_HEADER = struct.Struct("<I")  # version 1: the body length alone


def encode_record(record: dict[str, Any]) -> bytes:
    """One record in the version-2 layout (header + body)."""
    body = pack(encode_value(record))
    return _header(body) + body


def _header(body: bytes) -> bytes:
    fields = _FIELDS.pack(MAGIC, VERSION, len(body), zlib.crc32(body))
    return fields + _CRC.pack(zlib.crc32(fields))


def _check(data: bytes, offset: int) -> tuple[int | None, str]:
    """(end, "") for a valid record at ``offset``, else (None, why); why is "torn" when the bytes from
    ``offset`` on are the start of a record cut short."""
    head = data[offset : offset + HEADER_SIZE]
    if len(head) < HEADER_SIZE:
        prefix = (MAGIC + bytes([VERSION]))[: len(head)]
        return None, "torn" if head[: len(prefix)] == prefix else "damaged header"
    magic, version, length, body_crc = _FIELDS.unpack_from(head)
    if magic != MAGIC:
        return None, "no record header (bad magic)"
    if _CRC.unpack_from(head, _FIELDS.size)[0] != zlib.crc32(head[: _FIELDS.size]):
        return None, "header checksum mismatch"
    if version != VERSION:
        return None, f"unknown record version {version}"
    start = offset + HEADER_SIZE
    if start + length > len(data):
        return None, "torn"
    if zlib.crc32(memoryview(data)[start : start + length]) != body_crc:
        return None, "body checksum mismatch"
    return start + length, ""


def _next_record(data: bytes, start: int) -> int | None:
    """Offset of the next valid record from ``start`` on (resynchronisation), None if there is none."""
    offset = data.find(MAGIC, start)
    while offset != -1:
        if _check(data, offset)[0] is not None:
            return offset
        offset = data.find(MAGIC, offset + 1)
    return None


@dataclass
class _Parsed:
    records: list[dict[str, Any]] = field(default_factory=list)
    spans: list[tuple[int, int]] = field(default_factory=list)  # byte range of each record kept (version 1: body)
    damaged: list[tuple[int, int, str]] = field(default_factory=list)  # (offset, length, why)
    torn: tuple[int, int] | None = None  # (offset, length) of an incomplete last record
    legacy: bool = False


def _decode(data: bytes, start: int, end: int) -> dict[str, Any] | str:
    """The record in ``data[start:end]``, or why it cannot be decoded."""
    try:
        record = decode_value(unpack(data[start:end]))
    except CodecError as exc:
        return f"undecodable body ({exc})"
    return record if isinstance(record, dict) else f"body is a {type(record).__name__}, not a record"


def _parse(data: bytes) -> _Parsed:
    # a damaged first magic does not make a version-2 file look like version 1: any valid record does
    if not data.startswith(MAGIC) and _next_record(data, 0) is None:
        return _parse_legacy(data)
    parsed, offset = _Parsed(), 0
    while offset < len(data):
        end, why = _check(data, offset)
        if end is not None:
            record = _decode(data, offset + HEADER_SIZE, end)
            if isinstance(record, dict):
                parsed.records.append(record)
                parsed.spans.append((offset, end))
            else:
                parsed.damaged.append((offset, end - offset, record))
            offset = end
            continue
        resume = _next_record(data, offset + 1)
        if resume is None and why == "torn":
            parsed.torn = (offset, len(data) - offset)
            break
        resume = len(data) if resume is None else resume
        parsed.damaged.append((offset, resume - offset, "torn record followed by others" if why == "torn" else why))
        offset = resume
    return parsed


def _parse_legacy(data: bytes) -> _Parsed:
    """Version 1: records up to the first that cannot be read; no checksum, so no resynchronisation."""
    parsed, offset = _Parsed(legacy=bool(data)), 0
    while offset + _LEGACY_HEADER.size <= len(data):
        (length,) = _LEGACY_HEADER.unpack_from(data, offset)
        end = offset + _LEGACY_HEADER.size + length
        record = _decode(data, offset + _LEGACY_HEADER.size, end) if end <= len(data) else "torn"
        if not isinstance(record, dict):
            break
        parsed.records.append(record)
        parsed.spans.append((offset + _LEGACY_HEADER.size, end))  # the body: it is reframed on rewrite
        offset = end
    if offset < len(data):
        parsed.torn = (offset, len(data) - offset)
    return parsed


def _log_problems(path: Path, parsed: _Parsed, fate: str, torn_level: int, torn_fate: str) -> None:
    for offset, length, why in parsed.damaged:
        log.error("journal %s: damaged record at byte offset %d (%d bytes): %s; it is dropped and every later "
                  "good record kept; %s", path, offset, length, why, fate)
    if parsed.torn is not None and parsed.legacy:
        log.log(torn_level, "journal %s (layout version 1, no checksums): %d unreadable bytes at byte offset %d: "
                "a torn last record or damage; any record after them is lost to this layout; %s",
                path, parsed.torn[1], parsed.torn[0], fate)
    elif parsed.torn is not None:
        # the bytes cannot tell a crash mid-append (never acknowledged) from a record cut short after
        # its fsync (acknowledged): the line says both
        log.log(torn_level, "journal %s: incomplete last record at byte offset %d (%d bytes): a crash or an append "
                "in progress (not acknowledged yet), or a record cut short on disk after it was written, which may "
                "have been acknowledged; %s", path, *parsed.torn, torn_fate)


def _quarantine(path: Path) -> Path:
    """Copy ``path`` to ``<path>.corrupt-<unix time>`` (never over an earlier copy), fsynced."""
    stamp = int(time.time())
    target, n = path.with_name(f"{path.name}.corrupt-{stamp}"), 0
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}.corrupt-{stamp}.{n}")
    shutil.copyfile(path, target)
    with open(target, "rb") as f:
        os.fsync(f.fileno())
    return target


@dataclass
class RecoveryReport:
    """What :meth:`Journal.recover` found and did."""

    records: list[dict[str, Any]]  # every good record, in order
    damaged: list[tuple[int, int, str]]  # (byte offset, length, why) of each record dropped
    torn_bytes: int = 0  # an incomplete last record, cut off (a crash mid-append, or cut short on disk)
    legacy: bool = False  # the file was in layout version 1 and was rewritten in version 2
    quarantine: Path | None = None  # copy of the original file, kept when anything was dropped

    @property
    def clean(self) -> bool:
        return not self.damaged and not self.torn_bytes and not self.legacy


class Journal:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # appending behind torn or damaged bytes would hide every new record from the reader
        if self.path.exists() and not _is_clean(self.path.read_bytes()):
            Journal.recover(self.path)
        self._file = open(self.path, "ab")  # noqa: SIM115 (lives as long as the journal)

    def write(self, record: dict[str, Any]) -> None:
        """Buffer one record; it is durable only after :meth:`sync`."""
        body = pack(encode_value(record))
        self._file.write(_header(body))
        self._file.write(body)  # apart: no copy of a large body

    def sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def truncate(self) -> None:
        self._file.truncate(0)
        self._file.seek(0)
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    @staticmethod
    def read(path: str | Path) -> list[dict[str, Any]]:
        """Every good record, read only: damaged ones are logged (with their offsets) and skipped, a torn
        last record (crash mid-append) is ignored; nothing is written."""
        path = Path(path)
        if not path.exists():
            return []
        parsed = _parse(path.read_bytes())
        # a torn tail may be a live writer's append in progress: no warning for it here
        _log_problems(path, parsed, "the file is left as it is (read only)", logging.INFO,
                      "it is ignored and the file left as it is")
        return parsed.records

    @staticmethod
    def recover(path: str | Path) -> RecoveryReport:
        """Read the journal and repair it for appending: cut a torn tail, drop damaged records (after
        copying the original to a quarantine file), rewrite a version-1 file in version 2."""
        path = Path(path)
        if not path.exists():
            return RecoveryReport([], [])
        data = path.read_bytes()
        parsed = _parse(data)
        torn = parsed.torn[1] if parsed.torn else 0
        report = RecoveryReport(parsed.records, parsed.damaged, torn, parsed.legacy)
        if parsed.damaged or (parsed.legacy and torn):
            report.quarantine = _quarantine(path)
        _log_problems(path, parsed, f"the original is kept in {report.quarantine}", logging.WARNING,
                      "it is cut off before anything is appended")
        if parsed.damaged or parsed.legacy:
            kept = [data[start:end] for start, end in parsed.spans]
            if parsed.legacy:  # the spans are bare bodies: give each its version-2 header
                kept = [_header(body) + body for body in kept]
                log.info("journal %s: rewritten from layout version 1 to 2 (%d records)", path, len(kept))
            atomic_write_bytes(path, b"".join(kept))
        elif torn:
            # only the never-acknowledged tail goes: cut it in place, no rewrite
            with open(path, "r+b") as f:
                f.truncate(parsed.torn[0])
                os.fsync(f.fileno())
        return report


def _is_clean(data: bytes) -> bool:
    """Whether ``data`` is empty or version-2 records that end exactly at its end (checksums only)."""
    offset = 0
    if data and not data.startswith(MAGIC):
        return False
    while offset < len(data):
        offset = _check(data, offset)[0]
        if offset is None:
            return False
    return True
