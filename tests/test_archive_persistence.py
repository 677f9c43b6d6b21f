"""Saving and loading archives: round trips, atomicity under crashes, hostile files, versions."""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pdo.archive_service import (
    SCHEMA_VERSION,
    Archive,
    GridArchive,
    PriorityArchive,
    load_archive,
    save_archive,
)
from pdo.archive_service import persistence as persistence_module
from pdo.archive_service.persistence import archive_to_document, encode_document
from pdo.records import files as files_module
from pdo.wire.codec import pack, unpack

FIXTURE = Path(__file__).parent / "data" / "archive_v1_grid.pdoa"


def snapshot(archive: Archive) -> bytes:
    return pack(archive_to_document(archive))


def payload(i: int):
    return {
        "policy": {"w": np.full((3, 4), i, dtype=np.float32), "b": np.arange(i, i + 4, dtype=np.int64)},
        "name": f"agent-{i}",
        "raw": bytes([i % 256]) * 3,
        "nested": [1, 2.5, None, True, {"x": np.array([np.nan, np.inf, -1.0])}],
    }


def make(kind: str) -> Archive:
    archive = GridArchive((5, 4), ((0, 1), (-1, 1)), qd_offset=-3.0) if kind == "grid" else PriorityArchive(7)
    rng = np.random.default_rng(0)
    for i in range(40):
        archive.add(
            payload(i) if i % 3 else f"string-agent-{i}",
            float(np.round(rng.normal(), 1)),  # ties on purpose: their order must survive
            rng.uniform(-0.2, 1.2, size=2),
            origin="diversity" if i % 2 else "reward",
            learner=None if i % 5 == 0 else i % 4,
            step=10 * i,
            time=1.7e9 + i / 3,
        )
    return archive


def assert_payload_equal(a, b) -> None:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b, equal_nan=True)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for k in a:
            assert_payload_equal(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert isinstance(b, list) and len(a) == len(b)  # tuples come back as lists
        for x, y in zip(a, b, strict=True):
            assert_payload_equal(x, y)
    else:
        assert type(a) is type(b) and a == b


def assert_archives_equal(a: Archive, b: Archive) -> None:
    assert type(a) is type(b) and a.params == b.params and a.stats() == b.stats()
    assert len(a.elites()) == len(b.elites())
    for x, y in zip(a.elites(), b.elites(), strict=True):
        fields = ("id", "fitness", "descriptor", "origin", "learner", "step", "time", "cell")
        assert [getattr(x, f) for f in fields] == [getattr(y, f) for f in fields]
        assert_payload_equal(x.agent, y.agent)
    assert [e.id for e in a.top(100)] == [e.id for e in b.top(100)]
    assert snapshot(a) == snapshot(b)


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize("kind", ["grid", "priority"])
def test_round_trip(tmp_path: Path, kind: str) -> None:
    original = make(kind)
    path = tmp_path / "a.pdoa"
    original.save(path)
    loaded = type(original).load(path)
    assert_archives_equal(original, loaded)
    assert_archives_equal(original, load_archive(path))
    # The loaded archive behaves like the original from here on (ties, evictions, counters).
    rng = np.random.default_rng(1)
    for i in range(30):
        f, d = float(np.round(rng.normal(), 1)), rng.uniform(-0.2, 1.2, size=2)
        assert original.add(i, f, d, elite_id=f"n{i}", time=0.0) == loaded.add(
            i, f, d, elite_id=f"n{i}", time=0.0
        )
    assert_archives_equal(original, loaded)


def test_round_trip_empty_and_torch_payload(tmp_path: Path) -> None:
    empty = PriorityArchive(3, qd_offset=0.5, descriptor_dim=4)
    empty.save(tmp_path / "e.pdoa")
    assert_archives_equal(empty, PriorityArchive.load(tmp_path / "e.pdoa"))
    p = PriorityArchive(3)
    p.add({"t": torch.arange(4, dtype=torch.float32), "tuple": (1, "x")}, 1.0, elite_id="t", time=5.0)
    p.save(tmp_path / "t.pdoa")
    agent = load_archive(tmp_path / "t.pdoa").get("t").agent
    assert isinstance(agent["t"], np.ndarray) and agent["t"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert agent["tuple"] == [1, "x"]


def test_load_of_the_wrong_class(tmp_path: Path) -> None:
    make("priority").save(tmp_path / "p.pdoa")
    with pytest.raises(ValueError, match="priority"):
        GridArchive.load(tmp_path / "p.pdoa")
    assert isinstance(Archive.load(tmp_path / "p.pdoa"), PriorityArchive)


def test_unencodable_payload_leaves_the_target_alone(tmp_path: Path) -> None:
    path = tmp_path / "a.pdoa"
    p = PriorityArchive(2)
    p.add("fine", 1.0)
    p.save(path)
    before = path.read_bytes()
    p.add(object(), 2.0)
    with pytest.raises(TypeError, match="object"):
        p.save(path)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["a.pdoa"]


def test_save_keeps_the_mode_of_the_replaced_file(tmp_path: Path) -> None:
    path = tmp_path / "a.pdoa"
    make("grid").save(path)
    assert path.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600
    path.chmod(0o640)
    make("grid").save(path)
    assert path.stat().st_mode & 0o777 == 0o640


# ---------------------------------------------------------------- atomicity


@pytest.mark.parametrize("failure", ["write", "fsync", "replace"])
def test_failed_save_keeps_old_file_and_removes_temp(tmp_path: Path, monkeypatch, failure: str) -> None:
    path = tmp_path / "a.pdoa"
    old = make("grid")
    old.save(path)
    before = path.read_bytes()
    real_write_all = files_module._write_all

    def half_then_fail(fd: int, data) -> None:
        real_write_all(fd, memoryview(data)[: len(data) // 2])
        raise OSError("disk full (simulated)")

    def boom(*args, **kwargs):
        raise OSError(f"{failure} failed (simulated)")

    if failure == "write":
        monkeypatch.setattr(files_module, "_write_all", half_then_fail)
    else:
        monkeypatch.setattr(files_module.os, failure, boom)
    with pytest.raises(OSError, match="simulated"):
        make("priority").save(path)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["a.pdoa"]  # no temp file left
    assert path.read_bytes() == before
    assert_archives_equal(old, load_archive(path))


SAVER = r"""
import sys
import numpy as np
from pdo.archive_service import PriorityArchive

archive = PriorityArchive(capacity=25)
for i in range(25):  # 25 x 8 MB of weights, about 200 MB per save
    archive.add({"w": np.full(2_000_000, i, dtype=np.float32)}, float(i))
print("ready", flush=True)
for _ in range(20):
    archive.save(sys.argv[1])
"""


@pytest.mark.slow
def test_sigkill_during_save_leaves_previous_file_intact(tmp_path: Path) -> None:
    path = tmp_path / "archive.pdoa"
    original = make("grid")
    original.save(path)
    before = path.read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-c", SAVER, str(path)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 120)
        assert ready and proc.stdout.readline() == b"ready\n", "saver did not start"
        deadline = time.monotonic() + 60
        killed = False
        while not killed:
            assert proc.poll() is None, "saver exited before it could be killed"
            assert time.monotonic() < deadline, "no temp file appeared"
            for tmp in tmp_path.glob(f".{path.name}.*.tmp"):
                with contextlib.suppress(FileNotFoundError):  # gone between glob and stat
                    if tmp.stat().st_size > 0:  # mid-write (or mid-fsync): kill now
                        os.kill(proc.pid, signal.SIGKILL)
                        killed = True
                        break
            time.sleep(0.0005)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert path.read_bytes() == before
    assert_archives_equal(original, load_archive(path))
    # The killed save left its partial temp file (stale, harmless) beside the intact target.
    assert len(list(tmp_path.glob(f".{path.name}.*.tmp"))) == 1


# ---------------------------------------------------------------- hostile or foreign files


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_truncated_files_are_rejected(tmp_path: Path) -> None:
    make("grid").save(tmp_path / "a.pdoa")
    data = (tmp_path / "a.pdoa").read_bytes()
    cuts = sorted({*range(0, 64), *np.linspace(64, len(data) - 1, 60).astype(int).tolist()})
    for cut in cuts:
        with pytest.raises(ValueError, match=r"not a readable PDO archive|empty"):
            load_archive(write(tmp_path / "cut.pdoa", data[:cut]))


def test_garbled_files_are_rejected(tmp_path: Path) -> None:
    make("priority").save(tmp_path / "a.pdoa")
    data = bytearray((tmp_path / "a.pdoa").read_bytes())
    garbled = [
        bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)),
        b"\xc1" + bytes(data[1:]),  # 0xc1 is never used by msgpack
        bytes(data) + b"trailing junk",
        bytes(data[:10]) + b"\xff" * 20 + bytes(data[30:]),
    ]
    for i, blob in enumerate(garbled):
        with pytest.raises(ValueError, match=r"a\.pdoa|g\d\.pdoa"):
            load_archive(write(tmp_path / f"g{i}.pdoa", blob))


# What ``pickle.dumps({"a": 1}, protocol=4)`` produces, written out by hand: no pickle import.
PICKLE_PROTOCOL_4 = b"\x80\x04\x95\x0a\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01a\x94K\x01s."


def test_pickle_file_is_rejected_without_unpickling(tmp_path: Path) -> None:
    for blob in (PICKLE_PROTOCOL_4, b"\x80\x02}q\x00."):
        with pytest.raises(ValueError, match="pickle"):
            load_archive(write(tmp_path / "p.pdoa", blob))
    with pytest.raises(ValueError, match="not a readable"):  # protocol 0: plain text opcodes
        load_archive(write(tmp_path / "p0.pdoa", b"(dp0\nVa\np1\nI1\ns."))


def doc_of(archive: Archive) -> dict:
    return unpack(pack(archive_to_document(archive)))


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda d: d.update(format="something-else"), "not a PDO archive file"),
        (lambda d: d.pop("format"), "not a PDO archive file"),
        (lambda d: d.update(schema_version=SCHEMA_VERSION + 1), "newer than this code supports"),
        (lambda d: d.update(schema_version="1"), "schema_version must be an int"),
        (lambda d: d.update(schema_version=0), "no migration"),
        (lambda d: d.update(kind="hexagonal"), "unknown archive kind"),
        (lambda d: d.pop("counters"), "document keys"),
        (lambda d: d.update(extra=1), "document keys"),
        (lambda d: d["params"].update(dims=[0, 4]), ">= 1"),
        (lambda d: d["params"].update(colour="red"), "bad params"),
        (lambda d: d["counters"].update(num_inserted=10**6), "num_inserted"),
        (lambda d: d["counters"].update(num_adds=-1), "num_adds"),
        (lambda d: d["elites"][0].update(fitness=math.nan), "fitness must be finite"),
        (lambda d: d["elites"][0].update(descriptor=[0.5]), "length"),
        (lambda d: d["elites"][0].update(cell=d["elites"][0]["cell"] + 1), "stored cell"),
        (
            lambda d: d["elites"][1].update(
                descriptor=d["elites"][0]["descriptor"], cell=d["elites"][0]["cell"]
            ),
            "conflicts",
        ),
        (lambda d: d["elites"][1].update(id=d["elites"][0]["id"]), "appears twice"),
        (lambda d: d["elites"][1].update(seq=d["elites"][0]["seq"]), "duplicated"),
        (lambda d: d["elites"][0].update(id=None), "elite_id"),
        (lambda d: d["elites"][0].update(time=None), "time"),
        (lambda d: d["elites"][0].update(origin="luck"), "origin"),
        (lambda d: d["elites"][0].pop("agent"), "expected keys"),
        (lambda d: d["elites"].append("not a map"), "expected keys"),
        (
            lambda d: d["elites"][0].update(
                agent={"$tensor": {"dtype": "float32", "shape": [9], "data": b"x"}}
            ),
            "needs 36 bytes",
        ),
        (
            lambda d: d["elites"][0].update(
                agent={"$tensor": {"dtype": "object", "shape": [1], "data": b"x"}}
            ),
            "not allowed",
        ),
    ],
)
def test_inconsistent_documents_are_rejected(tmp_path: Path, mutate, match: str) -> None:
    doc = doc_of(make("grid"))
    mutate(doc)
    with pytest.raises(ValueError, match=match):  # sealed with a valid checksum: the content is what is refused
        load_archive(write(tmp_path / "bad.pdoa", encode_document(doc)))


@pytest.mark.parametrize("blob", [pack([1, 2, 3]), pack("pdo-archive"), b'{"format": "pdo-archive"}', b""])
def test_foreign_files_are_rejected(tmp_path: Path, blob: bytes) -> None:
    with pytest.raises(ValueError, match=r"bad\.pdoa"):
        load_archive(write(tmp_path / "bad.pdoa", blob))


def test_over_capacity_priority_file_is_rejected(tmp_path: Path) -> None:
    doc = doc_of(make("priority"))
    doc["params"]["capacity"] = 3
    with pytest.raises(ValueError, match="over capacity"):
        load_archive(write(tmp_path / "bad.pdoa", encode_document(doc)))


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_archive(tmp_path / "nope.pdoa")


# ---------------------------------------------------------------- versions and migrations


def test_migrations_are_applied_in_order(tmp_path: Path, monkeypatch) -> None:
    original = make("grid")
    doc = doc_of(original)
    # Pretend v1 was reached from a v-1 format that called the elites "members" and had no
    # counters: the registered migrations must run in order and produce a loadable v1 doc.
    old = {**doc, "schema_version": -1, "members": doc["elites"]}
    del old["elites"], old["counters"]
    calls = []

    def from_minus_one(d: dict) -> dict:
        calls.append(-1)
        members = d.pop("members")
        return {**d, "schema_version": 0, "elites": members}

    def from_zero(d: dict) -> dict:
        calls.append(0)
        return {**d, "schema_version": 1, "counters": doc["counters"]}

    monkeypatch.setitem(persistence_module.MIGRATIONS, -1, from_minus_one)
    monkeypatch.setitem(persistence_module.MIGRATIONS, 0, from_zero)
    loaded = load_archive(write(tmp_path / "old.pdoa", pack(old)))
    assert calls == [-1, 0]
    assert_archives_equal(original, loaded)


def test_a_migration_must_bump_the_version(tmp_path: Path, monkeypatch) -> None:
    doc = {**doc_of(make("grid")), "schema_version": 0}
    monkeypatch.setitem(persistence_module.MIGRATIONS, 0, lambda d: d)
    with pytest.raises(ValueError, match="did not produce version 1"):
        load_archive(write(tmp_path / "old.pdoa", pack(doc)))


def test_v1_fixture_still_loads() -> None:
    raw = unpack(FIXTURE.read_bytes())
    assert (raw["format"], raw["schema_version"], raw["kind"]) == ("pdo-archive", 1, "grid")
    archive = load_archive(FIXTURE)
    assert isinstance(archive, GridArchive)
    assert archive.params == {"dims": [3, 2], "ranges": [[0.0, 1.0], [-1.0, 1.0]], "qd_offset": -1.0}
    assert archive.stats().as_dict() == {
        "num_elites": 3,
        "coverage": 0.5,
        "qd_score": 6.5,
        "qd_score_raw": 3.5,
        "qd_offset": -1.0,
        "qd_score_min": 3.5 - 3 * -0.75,  # offset by the archive's own minimum
        "max_fitness": 3.0,
        "min_fitness": -0.75,
        "mean_fitness": pytest.approx(7 / 6),
        "num_cells_or_capacity": 6,
        "num_adds": 5,
        "num_inserted": 4,
    }
    weights, replacer, string = archive.elites()  # cell order
    assert (weights.id, weights.cell, weights.fitness, weights.descriptor) == (
        "e-weights",
        0,
        1.25,
        (0.1, -0.5),
    )
    assert (weights.origin, weights.learner, weights.step, weights.time) == ("reward", 0, 100, 1700000000.5)
    assert weights.agent["arch"] == "mlp"
    w = weights.agent["weights"]
    assert w["w"].dtype == np.float32 and w["w"].tolist() == [[0.0, 0.25, 0.5], [0.75, 1.0, 1.25]]
    assert w["b"].dtype == np.float32 and w["b"].tolist() == [0.5, -0.5]
    assert w["steps"].dtype == np.int64 and w["steps"].tolist() == [1, 2, 3]
    assert (replacer.id, replacer.cell, replacer.agent, replacer.learner) == ("e-replacer", 3, "replacer", 2)
    assert (string.id, string.cell, string.agent, string.origin) == (
        "e-string",
        5,
        "policy-as-string",
        "diversity",
    )
    assert string.fitness == -0.75 and string.time == 1700000001.0
    # The tie with e-weights was lost, and e-replaced was replaced: neither is held.
    assert "e-tie" not in archive and "e-replaced" not in archive


def test_save_archive_function(tmp_path: Path) -> None:
    archive = make("priority")
    save_archive(archive, str(tmp_path / "s.pdoa"))  # str paths work too
    assert_archives_equal(archive, load_archive(str(tmp_path / "s.pdoa")))
