"""Journal and snapshot integrity: torn tails, flipped bits, old layouts, edited snapshots, restarts."""

from __future__ import annotations

import logging
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from pdo.archive_service import GridArchive, PriorityArchive, load_archive
from pdo.archive_service.book import JOURNAL_NAME, SNAPSHOT_NAME, ArchiveBook
from pdo.archive_service.journal import HEADER_SIZE, MAGIC, Journal, encode_record
from pdo.archive_service.persistence import ArchiveFileError, ArchiveIntegrityError, archive_to_document
from pdo.config import GridArchiveConfig, PriorityArchiveConfig
from pdo.wire import codec, protocol
from pdo.wire.protocol import AgentSubmission, EliteInfo


def record(i: int) -> dict:
    return {"id": f"r{i}", "fitness": float(i), "state": {"w": np.arange(3, dtype=np.float32) + i}}


def ids(records: list[dict]) -> list[str]:
    return [r["id"] for r in records]


def write_journal(path: Path, records: list[dict]) -> list[int]:
    """Journal ``records`` through :class:`Journal`; the byte offset of each record, then the file's end."""
    journal = Journal(path)
    for r in records:
        journal.write(r)
    journal.sync()
    journal.close()
    offsets = [0]
    for r in records:
        offsets.append(offsets[-1] + len(encode_record(r)))
    assert offsets[-1] == path.stat().st_size
    return offsets


def quarantined(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f"{path.name}.corrupt-*"))


# ---------------------------------------------------------------- journal: torn tails


@pytest.mark.parametrize("cut", [1, 4, HEADER_SIZE - 1, HEADER_SIZE, HEADER_SIZE + 5, -1])
@pytest.mark.parametrize("reopen", ["recover", "constructor"])
def test_torn_tail_is_cut_before_new_records_are_appended(tmp_path: Path, cut: int, reopen: str) -> None:
    path = tmp_path / "j"
    n = 5
    good = write_journal(path, [record(i) for i in range(n)])[-1]
    torn = encode_record(record(99))[:cut]  # a crash mid-append: never acknowledged
    with open(path, "ab") as f:
        f.write(torn)
    if reopen == "recover":
        report = Journal.recover(path)
        assert ids(report.records) == [f"r{i}" for i in range(n)]
        assert report.torn_bytes == len(torn) and not report.damaged and report.quarantine is None
    journal = Journal(path)  # the constructor recovers too when nobody did
    assert path.stat().st_size == good  # cut at the end of the last good record
    for i in range(n, n + 3):
        journal.write(record(i))
    journal.sync()
    journal.close()
    assert ids(Journal.read(path)) == [f"r{i}" for i in range(n + 3)]
    again = Journal.recover(path)
    assert again.clean and ids(again.records) == [f"r{i}" for i in range(n + 3)]
    assert quarantined(path) == []


def test_the_torn_tail_log_line_claims_no_more_than_the_journal_knows(tmp_path: Path, caplog) -> None:
    """Issue 29, item 7: the line said "never acknowledged", but a tail cut short after its fsync (a
    truncated file, a damaged disk) looks the same as a crash mid-append, and that record was acknowledged."""
    path = tmp_path / "j"
    good = write_journal(path, [record(i) for i in range(3)])
    with open(path, "r+b") as f:  # the last record, acknowledged, then cut short on disk
        f.truncate(good[-1] - 3)
    with caplog.at_level(logging.INFO, logger="pdo.archive_service.journal"):
        assert ids(Journal.read(path)) == ["r0", "r1"]
        (read,) = caplog.messages
        caplog.clear()
        assert Journal.recover(path).torn_bytes > 0
        (recovered,) = caplog.messages
    for line in (read, recovered):
        assert "never acknowledged" not in line and "may have been acknowledged" in line, line
        assert f"byte offset {good[-2]}" in line
    assert "left as it is" in read and "cut off" in recovered


# ---------------------------------------------------------------- journal: flipped bytes


@pytest.mark.parametrize("mask", [0xFF, 0x40, 0x01])
def test_a_flipped_byte_loses_exactly_its_record(tmp_path: Path, caplog, mask: int) -> None:
    records = [record(i) for i in range(6)]
    original = tmp_path / "original"
    offsets = write_journal(original, records)
    data = original.read_bytes()
    tried = 0
    for victim in range(len(records)):
        start, end = offsets[victim], offsets[victim + 1]
        for position in range(start, end):  # every header, checksum and body byte of the record
            case = tmp_path / f"{victim}-{position}"
            case.mkdir()
            path = case / "journal"
            damaged = bytearray(data)
            damaged[position] ^= mask
            path.write_bytes(damaged)
            expected = [r["id"] for k, r in enumerate(records) if k != victim]
            where = f"{path}: damaged record at byte offset {start} "

            caplog.clear()
            with caplog.at_level(logging.WARNING, logger="pdo.archive_service.journal"):
                assert ids(Journal.read(path)) == expected, (victim, position)
            assert any(where in m for m in caplog.messages), (victim, position, caplog.messages)
            assert path.read_bytes() == damaged  # read only

            caplog.clear()
            with caplog.at_level(logging.WARNING, logger="pdo.archive_service.journal"):
                report = Journal.recover(path)
            assert ids(report.records) == expected, (victim, position)
            assert [d[0] for d in report.damaged] == [start]
            assert any(where in m and str(report.quarantine) in m for m in caplog.messages)
            assert quarantined(path) == [report.quarantine] and report.quarantine.read_bytes() == damaged
            assert ids(Journal.read(path)) == expected and Journal.recover(path).clean  # rewritten without it
            tried += 1
    assert tried == len(data)


def test_damaged_records_in_the_middle_and_a_torn_tail_together(tmp_path: Path) -> None:
    path = tmp_path / "j"
    offsets = write_journal(path, [record(i) for i in range(6)])
    data = bytearray(path.read_bytes())
    data[offsets[1] + HEADER_SIZE + 2] ^= 0xFF  # body of r1
    data[offsets[3] + 6] ^= 0xFF  # length of r3
    data += encode_record(record(6))[:-3]
    path.write_bytes(data)
    report = Journal.recover(path)
    assert ids(report.records) == ["r0", "r2", "r4", "r5"]
    assert [d[0] for d in report.damaged] == [offsets[1], offsets[3]] and report.torn_bytes > 0
    assert report.quarantine.read_bytes() == data
    journal = Journal(path)
    journal.write(record(7))
    journal.sync()
    journal.close()
    assert ids(Journal.read(path)) == ["r0", "r2", "r4", "r5", "r7"]


def test_a_damaged_record_is_quarantined_apart_from_an_earlier_copy(tmp_path: Path) -> None:
    path = tmp_path / "j"
    for n in range(2):  # two recoveries within the same second: two copies
        offsets = write_journal(path, [record(i) for i in range(3)])
        data = bytearray(path.read_bytes())
        data[offsets[1] + HEADER_SIZE] ^= 0xFF
        path.write_bytes(data)
        assert ids(Journal.recover(path).records) == ["r0", "r2"]
        assert len(quarantined(path)) == n + 1
        path.unlink()


# ---------------------------------------------------------------- journal: the layout without checksums


def legacy_bytes(records: list[dict]) -> bytes:
    out = b""
    for r in records:
        body = codec.pack(codec.encode_value(r))
        out += struct.pack("<I", len(body)) + body
    return out


def test_old_layout_journal_still_reads_and_is_rewritten_for_appending(tmp_path: Path) -> None:
    path = tmp_path / "j"
    path.write_bytes(legacy_bytes([record(i) for i in range(4)]))
    read = Journal.read(path)
    assert ids(read) == ["r0", "r1", "r2", "r3"]
    np.testing.assert_array_equal(read[2]["state"]["w"], np.arange(3, dtype=np.float32) + 2)
    assert read[2]["fitness"] == 2.0
    report = Journal.recover(path)
    assert report.legacy and not report.damaged and report.quarantine is None  # lossless: no copy needed
    assert path.read_bytes().startswith(MAGIC)
    journal = Journal(path)
    journal.write(record(4))
    journal.sync()
    journal.close()
    assert ids(Journal.read(path)) == ["r0", "r1", "r2", "r3", "r4"] and Journal.recover(path).clean


def test_old_layout_journal_with_a_torn_tail(tmp_path: Path, caplog) -> None:
    path = tmp_path / "j"
    data = legacy_bytes([record(i) for i in range(3)])
    data += legacy_bytes([record(3)])[:-2]
    path.write_bytes(data)
    assert ids(Journal.read(path)) == ["r0", "r1", "r2"]  # as the old reader did
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="pdo.archive_service.journal"):
        report = Journal.recover(path)
    assert ids(report.records) == ["r0", "r1", "r2"] and report.quarantine.read_bytes() == data
    assert any(str(path) in m and "layout version 1" in m for m in caplog.messages)
    assert ids(Journal.read(path)) == ["r0", "r1", "r2"] and Journal.recover(path).clean


def test_empty_and_missing_journals(tmp_path: Path) -> None:
    assert Journal.read(tmp_path / "none") == [] and Journal.recover(tmp_path / "none").clean
    (tmp_path / "empty").write_bytes(b"")
    assert Journal.read(tmp_path / "empty") == [] and Journal.recover(tmp_path / "empty").clean


# ---------------------------------------------------------------- snapshots


def small_grid() -> GridArchive:
    archive = GridArchive((4, 3), ((0, 1), (-1, 1)), qd_offset=-2.0)
    for i in range(8):
        archive.add({"w": np.full((2, 3), i, dtype=np.float32), "name": f"a{i}"}, float(i) / 2,
                    ((i % 4) / 4 + 0.1, (i % 3) / 1.5 - 0.9), elite_id=f"e{i}", step=i, time=1.7e9 + i)
    return archive


def body_range(data: bytes) -> tuple[int, int]:
    """Where the envelope's body (the elites) lies in a snapshot file."""
    body = codec.unpack(data)["body"]
    start = data.index(body)
    return start, start + len(body)


def test_edited_snapshot_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "a.pdoa"
    archive = small_grid()
    archive.save(path)
    data = path.read_bytes()
    start, end = body_range(data)
    assert start > 0 and end == len(data)  # the header part, then the body
    # the body: its first, last, and every 7th byte; and the bytes of one elite's fitness and weights
    fitness = data.index(codec.pack(3.5))
    weights = data.index(np.full((2, 3), 5, dtype=np.float32).tobytes())
    positions = {start, end - 1, *range(start, end, 7), *range(fitness, fitness + 9), *range(weights, weights + 24)}
    for position in sorted(positions):
        damaged = bytearray(data)
        damaged[position] ^= 0x01
        path.write_bytes(damaged)
        with pytest.raises(ArchiveIntegrityError, match=f"^{re.escape(str(path))}: checksum mismatch"):
            load_archive(path)
        assert path.read_bytes() == damaged  # never rewritten
    for position in range(start):  # every byte of the header part
        for mask in (0x01, 0x40, 0xFF):
            damaged = bytearray(data)
            damaged[position] ^= mask
            path.write_bytes(damaged)
            with pytest.raises(ArchiveFileError, match=f"^{re.escape(str(path))}: "):
                load_archive(path)
    # a damaged format or version reads as damage, not as a foreign file or one "newer than this code"
    version = data.index(codec.pack("schema_version")) + len(codec.pack("schema_version"))
    name = data.index(b"pdo-archive")
    for position in (version, name, name + 10):
        damaged = bytearray(data)
        damaged[position] ^= 0x01
        path.write_bytes(damaged)
        with pytest.raises(ArchiveIntegrityError, match="checksum mismatch"):
            load_archive(path)
    path.write_bytes(data)
    assert archive_to_document(load_archive(path)) == archive_to_document(archive)
    assert issubclass(ArchiveIntegrityError, ValueError)


def test_version_1_snapshot_still_loads(tmp_path: Path) -> None:
    archive = PriorityArchive(5)
    for i in range(7):
        archive.add({"w": np.arange(i, dtype=np.int64)}, float(i), elite_id=f"p{i}", time=1.0 + i)
    doc = {**archive_to_document(archive), "schema_version": 1}  # what the version-1 code wrote, as is
    (tmp_path / "v1.pdoa").write_bytes(codec.pack(doc))
    loaded = load_archive(tmp_path / "v1.pdoa")
    assert archive_to_document(loaded) == archive_to_document(archive)
    assert loaded.get("p6").agent["w"].tolist() == list(range(6))


def test_a_current_version_snapshot_without_its_checksum_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bare.pdoa"
    path.write_bytes(codec.pack(archive_to_document(small_grid())))  # schema_version 2, no envelope
    with pytest.raises(ArchiveIntegrityError, match="carry a checksum"):
        load_archive(path)


# ---------------------------------------------------------------- the archive book, end to end


def submission(name: str, fitness: float, seed: int) -> AgentSubmission:
    arrays = {"policy.w": np.random.default_rng(seed).standard_normal((4, 3)).astype(np.float32)}
    info = EliteInfo(id=name, fitness=fitness, origin="reward", learner=0, step=seed)
    return AgentSubmission(request_id=name, info=info, state=protocol.tensor_dict(arrays))


def submit(book: ArchiveBook, names: list[str]) -> None:
    replies = book.submit_many([submission(n, float(len(n)), seed=k) for k, n in enumerate(names)])
    assert all(r.inserted for r in replies)  # acknowledged


def crash_mid_append(directory: Path) -> None:
    """What a kill during an unacknowledged append leaves: part of a record at the journal's end."""
    with open(directory / JOURNAL_NAME, "ab") as f:
        f.write(encode_record({"id": "never-acknowledged", "state": {}})[:11])


def test_every_acknowledged_submission_survives_torn_appends_and_restarts(tmp_path: Path, caplog) -> None:
    caplog.set_level(logging.WARNING)
    config = PriorityArchiveConfig(capacity=50)
    book = ArchiveBook(config, tmp_path)
    submit(book, ["a0", "a1", "a2", "a3"])
    book.journal.close()  # killed: no snapshot, the journal's file closed as the OS does
    crash_mid_append(tmp_path)
    book = ArchiveBook(config, tmp_path)
    assert sorted(e.id for e in book.archive) == ["a0", "a1", "a2", "a3"]
    submit(book, ["b0", "b1", "b2"])
    book.journal.close()
    crash_mid_append(tmp_path)
    book = ArchiveBook(config, tmp_path)
    assert sorted(e.id for e in book.archive) == ["a0", "a1", "a2", "a3", "b0", "b1", "b2"]
    np.testing.assert_array_equal(book.archive.get("b2").agent["state"]["policy.w"],
                                  np.random.default_rng(2).standard_normal((4, 3)).astype(np.float32))
    book.close()  # snapshot, journal emptied
    assert sorted(e.id for e in ArchiveBook.read(config, tmp_path)) == ["a0", "a1", "a2", "a3", "b0", "b1", "b2"]
    assert list(tmp_path.glob("*.corrupt-*")) == []
    # each restart met only its own torn tail: nothing was ever appended behind torn bytes
    assert [r.levelname for r in caplog.records] == ["WARNING", "WARNING"]
    assert all("incomplete last record" in m for m in caplog.messages)


def test_the_book_refuses_to_start_on_an_edited_snapshot_and_keeps_it(tmp_path: Path, caplog) -> None:
    config = GridArchiveConfig(dims=[4], ranges=[(0.0, 1.0)])
    book = ArchiveBook(config, tmp_path)
    book.submit_many([AgentSubmission(request_id="g", info=EliteInfo(id="g", fitness=1.0, descriptor=[0.3]),
                                      state={})])
    book.close()
    snapshot = tmp_path / SNAPSHOT_NAME
    data = bytearray(snapshot.read_bytes())
    data[-5] ^= 0x01
    snapshot.write_bytes(data)
    crash_mid_append(tmp_path)
    journal = (tmp_path / JOURNAL_NAME).read_bytes()
    with caplog.at_level(logging.ERROR), pytest.raises(ArchiveIntegrityError, match=re.escape(str(snapshot))):
        ArchiveBook(config, tmp_path)
    assert any("refusing to start" in m for m in caplog.messages)
    assert snapshot.read_bytes() == data and (tmp_path / JOURNAL_NAME).read_bytes() == journal  # untouched
