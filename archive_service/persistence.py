"""Archive files: one msgpack document per archive, written atomically, loaded with migrations.

Document (the content; schema versions 1 and 2)::

    {"format": "pdo-archive", "schema_version": 2, "kind": "grid" | "priority",
     "params": {...constructor arguments...},
     "counters": {"num_adds": int, "num_inserted": int},
     "elites": [{"id", "agent", "fitness", "descriptor", "origin", "learner", "step", "time",
                 "cell", "seq"}, ...]}

``agent`` is the payload in :func:`pdo.wire.codec.encode_value` form (tensors as dtype + shape +
raw little-endian bytes); ``seq`` is the insertion sequence number that breaks fitness ties.
Nothing here unpickles: the only decoder is :func:`pdo.wire.codec.unpack`.

File layout. Version 1 files are the document itself, with no checksum. Since version 2 the
file is a checksummed envelope (:func:`encode_document`)::

    {"format": "pdo-archive", "schema_version": 2,
     "sha256": sha256(msgpack([format, schema_version]) + body), "body": msgpack(the rest)}

SHA-256 (one digest per file, cheap next to the write and its fsync) so that any alteration of
the content, a flipped bit or an edit, is refused with :class:`ArchiveIntegrityError` instead of
loading wrong elites. The digest covers the format and version too, so a damaged version reads as
damage, not as "newer than this code supports"; an older reader, meeting schema_version 2, asks
for an upgrade. :func:`load_archive` raises :class:`ArchiveFileError` (a ValueError) for every
file it refuses and never writes; the archive book refuses to start on one (the file is kept).

To change the format: bump :data:`SCHEMA_VERSION` and add ``MIGRATIONS[old] = fn`` turning an
``old`` document into an ``old + 1`` one, so files of every earlier version keep loading.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pdo.records.files import atomic_write_bytes
from pdo.wire.codec import CodecError, decode_value, encode_value, pack, unpack

if TYPE_CHECKING:
    from .base import Archive

FORMAT = "pdo-archive"
SCHEMA_VERSION = 2
#: the first schema version whose files are checksummed envelopes
SEALED_SINCE = 2
#: conventional file name suffix.
SUFFIX = ".pdoa"
#: ``{from_version: migrate}``; each function maps a document of ``from_version`` to one of
#: ``from_version + 1`` (and must set ``schema_version`` accordingly).
MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {
    # version 2 changed the file (the checksummed envelope, removed before migrating), not the content
    1: lambda doc: {**doc, "schema_version": 2},
}

_ELITE_KEYS = frozenset(
    {"id", "agent", "fitness", "descriptor", "origin", "learner", "step", "time", "cell", "seq"}
)
_DOC_KEYS = frozenset({"format", "schema_version", "kind", "params", "counters", "elites"})
_HEAD_KEYS = ("format", "schema_version")
_ENVELOPE_KEYS = frozenset({*_HEAD_KEYS, "sha256", "body"})


class ArchiveFileError(ValueError):
    """An archive file :func:`load_archive` refuses; the message starts with the file's path."""


class ArchiveIntegrityError(ArchiveFileError):
    """The file was altered or damaged: checksum mismatch, damaged envelope, or a missing checksum."""
_KINDS: dict[str, type[Archive]] = {}


def register_kind(kind: str, cls: type[Archive]) -> None:
    """Called by ``Archive.__init_subclass__``: files of ``kind`` load as ``cls``."""
    _KINDS[kind] = cls


# ---------------------------------------------------------------- document <-> archive


def archive_to_document(archive: Archive) -> dict[str, Any]:
    """The msgpack-ready document of ``archive`` (TypeError for a payload the codec lacks)."""
    return document_from_export(archive.kind, *archive._export())


def document_from_export(kind: str, params: dict[str, Any], counters: dict[str, int],
                         entries: list[tuple[Any, int]]) -> dict[str, Any]:
    """The document of an archive's ``_export()``: taken on the serving thread (a shallow copy, cheap),
    encoded on another (elites and their payloads are never mutated once admitted)."""
    elites = [_elite_record(e, seq) for e, seq in entries]
    return {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "kind": kind,
        "params": params,
        "counters": counters,
        "elites": elites,
    }


def _elite_record(e: Any, seq: int) -> dict[str, Any]:
    return {
        "id": e.id,
        "agent": encode_value(e.agent),
        "fitness": e.fitness,
        "descriptor": None if e.descriptor is None else list(e.descriptor),
        "origin": e.origin,
        "learner": e.learner,
        "step": e.step,
        "time": e.time,
        "cell": e.cell,
        "seq": seq,
    }


def _array_header(n: int) -> bytes:
    if n < 16:
        return bytes([0x90 | n])
    return b"\xdc" + n.to_bytes(2, "big") if n < 1 << 16 else b"\xdd" + n.to_bytes(4, "big")


class IncrementalEncoder:
    """Snapshot bytes, identical to ``encode_document(document_from_export(...))``, that encode each
    elite once: msgpack is compositional (a list is its header and its items' bytes), so the elites
    packed for an earlier snapshot are reused and only new ones are encoded. An elite never changes
    once admitted, and its id names it for good. Used by one thread at a time."""

    def __init__(self) -> None:
        self._packed: dict[str, bytes] = {}

    def encode(self, kind: str, params: dict[str, Any], counters: dict[str, int],
               entries: list[tuple[Any, int]]) -> bytes:
        packed = {e.id: self._packed.get(e.id) or pack(_elite_record(e, seq)) for e, seq in entries}
        self._packed = packed  # the evicted ones go
        head = {"format": FORMAT, "schema_version": SCHEMA_VERSION}
        content = {"kind": kind, "params": params, "counters": counters}
        body = b"".join([bytes([0x80 | (len(content) + 1)]), *(pack(k) + pack(v) for k, v in content.items()),
                         pack("elites"), _array_header(len(packed)), *packed.values()])
        return pack({**head, "sha256": _digest(*head.values(), body), "body": body})


def migrate(doc: dict[str, Any]) -> dict[str, Any]:
    """Bring a document of any supported version up to :data:`SCHEMA_VERSION` (ValueError)."""
    version = doc.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ValueError(f"schema_version must be an int, got {version!r}")
    if version > SCHEMA_VERSION:
        raise ValueError(
            f"schema_version {version} is newer than this code supports ({SCHEMA_VERSION}); "
            "upgrade PDO to read it"
        )
    while version < SCHEMA_VERSION:
        if version not in MIGRATIONS:
            raise ValueError(f"schema_version {version} is not supported (no migration to {version + 1})")
        doc = MIGRATIONS[version](doc)
        if doc.get("schema_version") != version + 1:
            raise ValueError(f"migration from schema_version {version} did not produce version {version + 1}")
        version += 1
    return doc


def document_to_archive(doc: Any) -> Archive:
    """Validate a decoded document (any version), migrate it and rebuild the archive."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"not a PDO archive file (format {found!r}, expected {FORMAT!r})")
    doc = migrate(doc)
    if set(doc) != _DOC_KEYS:
        raise ValueError(f"document keys {sorted(doc)} differ from {sorted(_DOC_KEYS)}")
    kind = doc["kind"]
    if kind not in _KINDS:
        raise ValueError(f"unknown archive kind {kind!r}; known: {sorted(_KINDS)}")
    params, counters, elites = doc["params"], doc["counters"], doc["elites"]
    if not isinstance(params, dict) or not isinstance(counters, dict) or not isinstance(elites, list):
        raise ValueError("params and counters must be maps and elites a list")
    records = []
    for i, record in enumerate(elites):
        if not isinstance(record, dict) or set(record) != _ELITE_KEYS:
            keys = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise ValueError(f"elite #{i}: expected keys {sorted(_ELITE_KEYS)}, got {keys}")
        records.append({**record, "agent": decode_value(record["agent"])})
    return _KINDS[kind]._rebuild(params, counters, records)


# ---------------------------------------------------------------- document <-> bytes


def _digest(format_: Any, version: Any, body: bytes) -> bytes:
    sha = hashlib.sha256(pack([format_, version]))
    sha.update(body)
    return sha.digest()


def encode_document(doc: dict[str, Any]) -> bytes:
    """The file bytes of ``doc``: its content packed into a checksummed envelope."""
    head = {key: doc.get(key) for key in _HEAD_KEYS}
    body = pack({key: value for key, value in doc.items() if key not in _HEAD_KEYS})
    return pack({**head, "sha256": _digest(*head.values(), body), "body": body})


def decode_document(data: bytes) -> Any:
    """The document in file bytes of any version, its checksum verified (CodecError, ArchiveIntegrityError)."""
    doc = unpack(data)
    if not isinstance(doc, dict):
        return doc  # refused by document_to_archive as foreign
    if "sha256" in doc or "body" in doc:
        if set(doc) != _ENVELOPE_KEYS or not isinstance(doc["body"], bytes) or not isinstance(doc["sha256"], bytes):
            raise ArchiveIntegrityError(f"damaged envelope (keys {sorted(doc)}, expected {sorted(_ENVELOPE_KEYS)})")
        head = [doc[key] for key in _HEAD_KEYS]
        if _digest(*head, doc["body"]) != doc["sha256"]:
            raise ArchiveIntegrityError(
                "checksum mismatch: the file was altered or damaged after it was written (sha256 of its "
                "content differs from the one it records)"
            )
        content = unpack(doc["body"])
        if not isinstance(content, dict) or _ENVELOPE_KEYS & set(content):
            raise ArchiveIntegrityError("the envelope's body is not an archive's content")
        return {**content, **dict(zip(_HEAD_KEYS, head, strict=True))}
    version = doc.get("schema_version")
    if type(version) is int and SEALED_SINCE <= version <= SCHEMA_VERSION:
        raise ArchiveIntegrityError(f"schema_version {version} files carry a checksum and this one has none")
    return doc


# ---------------------------------------------------------------- files


def save_archive(archive: Archive, path: str | os.PathLike[str]) -> None:
    """Save ``archive`` with every elite (payloads included) to ``path``, atomically.

    The whole document is encoded before the file system is touched, so an unencodable
    payload (TypeError) leaves ``path`` as it was.
    """
    atomic_write_bytes(path, encode_document(archive_to_document(archive)))


def _looks_like_pickle(data: bytes) -> bool:
    # Protocol 2+ pickles start with PROTO (0x80) and the protocol number.
    return len(data) >= 2 and data[0] == 0x80 and 2 <= data[1] <= 5


def load_archive(path: str | os.PathLike[str]) -> Archive:
    """Load an archive file of any kind and any supported schema version; nothing is written.

    Raises:
        ArchiveIntegrityError: the file was altered or damaged (checksum mismatch); an
            :class:`ArchiveFileError`.
        ArchiveFileError: a ValueError: the file is not a well-formed PDO archive (truncated,
            garbled, a pickle, another format, a newer schema_version, inconsistent content); the
            message starts with the path.
        OSError: the file cannot be read (e.g. FileNotFoundError).
    """
    data = Path(path).read_bytes()
    where = os.fspath(path)
    if _looks_like_pickle(data):
        raise ArchiveFileError(
            f"{where}: looks like a Python pickle; PDO archive files are msgpack and pickles are never loaded"
        )
    try:
        return document_to_archive(decode_document(data))
    except ArchiveIntegrityError as exc:
        raise ArchiveIntegrityError(f"{where}: {exc}") from None
    except CodecError as exc:
        raise ArchiveFileError(f"{where}: not a readable PDO archive file (damaged or truncated?): {exc}") from None
    except (ValueError, TypeError, KeyError) as exc:  # TypeError/KeyError: odd types in a crafted file
        raise ArchiveFileError(f"{where}: {exc}") from None
