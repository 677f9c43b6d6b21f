"""Archive files: one msgpack document per archive, written atomically, loaded with migrations.

Document (schema version 1)::

    {"format": "pdo-archive", "schema_version": 1, "kind": "grid" | "priority",
     "params": {...constructor arguments...},
     "counters": {"num_adds": int, "num_inserted": int},
     "elites": [{"id", "agent", "fitness", "descriptor", "origin", "learner", "step", "time",
                 "cell", "seq"}, ...]}

``agent`` is the payload in :func:`pdo.codec.encode_value` form (tensors as dtype + shape +
raw little-endian bytes); ``seq`` is the insertion sequence number that breaks fitness ties.
Nothing here unpickles: the only decoder is :func:`pdo.codec.unpack`.

To change the format: bump :data:`SCHEMA_VERSION` and add ``MIGRATIONS[old] = fn`` turning an
``old`` document into an ``old + 1`` one, so files of every earlier version keep loading.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pdo.codec import CodecError, decode_value, encode_value, pack, unpack
from pdo.files import atomic_write_bytes

if TYPE_CHECKING:
    from .base import Archive

FORMAT = "pdo-archive"
SCHEMA_VERSION = 1
#: conventional file name suffix.
SUFFIX = ".pdoa"
#: ``{from_version: migrate}``; each function maps a document of ``from_version`` to one of
#: ``from_version + 1`` (and must set ``schema_version`` accordingly).
MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {}

_ELITE_KEYS = frozenset(
    {"id", "agent", "fitness", "descriptor", "origin", "learner", "step", "time", "cell", "seq"}
)
_DOC_KEYS = frozenset({"format", "schema_version", "kind", "params", "counters", "elites"})
_KINDS: dict[str, type[Archive]] = {}


def register_kind(kind: str, cls: type[Archive]) -> None:
    """Called by ``Archive.__init_subclass__``: files of ``kind`` load as ``cls``."""
    _KINDS[kind] = cls


# ---------------------------------------------------------------- document <-> archive


def archive_to_document(archive: Archive) -> dict[str, Any]:
    """The msgpack-ready document of ``archive`` (TypeError for a payload the codec lacks)."""
    params, counters, entries = archive._export()
    elites = [
        {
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
        for e, seq in entries
    ]
    return {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "kind": archive.kind,
        "params": params,
        "counters": counters,
        "elites": elites,
    }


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


# ---------------------------------------------------------------- files


def save_archive(archive: Archive, path: str | os.PathLike[str]) -> None:
    """Save ``archive`` with every elite (payloads included) to ``path``, atomically.

    The whole document is encoded before the file system is touched, so an unencodable
    payload (TypeError) leaves ``path`` as it was.
    """
    atomic_write_bytes(path, pack(archive_to_document(archive)))


def _looks_like_pickle(data: bytes) -> bool:
    # Protocol 2+ pickles start with PROTO (0x80) and the protocol number.
    return len(data) >= 2 and data[0] == 0x80 and 2 <= data[1] <= 5


def load_archive(path: str | os.PathLike[str]) -> Archive:
    """Load an archive file of any kind and any supported schema version.

    Raises:
        ValueError: the file is not a well-formed PDO archive (truncated, garbled, a pickle,
            another format, a newer schema_version, inconsistent content); the message starts
            with the path.
        OSError: the file cannot be read (e.g. FileNotFoundError).
    """
    data = Path(path).read_bytes()
    where = os.fspath(path)
    if _looks_like_pickle(data):
        raise ValueError(
            f"{where}: looks like a Python pickle; PDO archive files are msgpack and pickles are never loaded"
        )
    try:
        return document_to_archive(unpack(data))
    except CodecError as exc:
        raise ValueError(f"{where}: not a readable PDO archive file: {exc}") from None
    except (ValueError, TypeError, KeyError) as exc:  # TypeError/KeyError: odd types in a crafted file
        raise ValueError(f"{where}: {exc}") from None
