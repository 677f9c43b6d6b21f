"""Valid-looking but hostile input to the archive (issue 12): absurd fitness, keys that are not
keys, a snapshot that cannot be written. Each is refused or survived; none ends the service."""

import functools
import shutil

import numpy as np
import pytest

from pdo.agent.schema import AgentSchema
from pdo.archive_service.book import ArchiveBook
from pdo.archive_service.priority import PriorityArchive
from pdo.archive_service.service import ArchiveService
from pdo.archive_service.stats import compute_stats
from pdo.config import PriorityArchiveConfig, RunConfig
from pdo.records.run_lock import RunDirLocked
from pdo.wire import codec, protocol
from pdo.wire.bus import LocalBus, RefusedError
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteInfo, ProtocolError, SubmitReply


@functools.cache
def _agent() -> dict:
    """A state of the runs' layout here (the default env), as the archive requires."""
    return protocol.tensor_dict(AgentSchema.for_run(RunConfig()).example())


def _submission(name: str, fitness: float, descriptor=None) -> AgentSubmission:
    info = EliteInfo(id=name, fitness=fitness, descriptor=descriptor)
    return AgentSubmission(request_id=name, info=info, state=_agent())


def _service(tmp_path, **archive) -> tuple[ArchiveService, LocalBus, RunKeys]:
    config = RunConfig(run_id="hostile", archive={"kind": "priority", "capacity": 8, **archive})
    bus = LocalBus()
    return ArchiveService(config, tmp_path, bus), bus, RunKeys("hostile")


def test_two_huge_but_finite_fitnesses_are_refused_and_the_service_goes_on(tmp_path):
    """The reproduced defect: 1.7e308 is finite, two of them overflowed the stats' fsum, and the
    stats publish killed the archive for the rest of the run."""
    service, bus, keys = _service(tmp_path)
    for name in ("poison-1", "poison-2"):
        with pytest.raises(RefusedError, match=r"fitness 1\.7e\+308 is outside the run's bounds"):
            bus.request(keys.archive_submit, _submission(name, 1.7e308), SubmitReply)
    assert len(service.book.archive) == 0 and service.book.num_submissions == 0  # unchanged
    assert bus.request(keys.archive_submit, _submission("fine", 1e9), SubmitReply).inserted  # the bound itself
    service._last_stats = -1e9  # the stats publish is due at this poll
    assert service.poll() is True
    assert bus.request_json(keys.archive_stats)["max_fitness"] == 1e9
    service.close()


def test_a_descriptor_beyond_its_bound_is_refused(tmp_path):
    service, bus, keys = _service(tmp_path, descriptor_bound=10.0)
    with pytest.raises(RefusedError, match="descriptor value is outside the run's bound"):
        bus.request(keys.archive_submit, _submission("far", 1.0, [0.0, 11.0]), SubmitReply)
    service.close()


def test_per_task_bounds_come_from_the_config_and_must_make_sense():
    assert PriorityArchiveConfig(fitness_bounds=(-2001, 1001)).fitness_bounds == (-2001, 1001)
    for bad in ((1.0, 1.0), (float("-inf"), 0.0), (-1e300, 1e300)):
        with pytest.raises(ValueError):
            PriorityArchiveConfig(fitness_bounds=bad)


def test_stats_never_raise_even_past_the_float_range():
    stats = compute_stats([1.7e308, 1.7e308], slots=4, qd_offset=0.0, num_adds=2, num_inserted=2)
    assert stats.qd_score_raw == float("inf") and stats.max_fitness == 1.7e308


@pytest.mark.parametrize("bad", ["a/b", "*", "x?y", "../..", "a b", "..", ".", "a$*", "$*"])
def test_ids_that_are_not_key_chunks_are_refused_everywhere(bad):
    with pytest.raises(ValueError):
        EliteInfo(id=bad, fitness=1.0)
    raw = _submission("ok", 1.0).model_dump(mode="python")
    raw["request_id"] = raw["info"]["id"] = bad
    with pytest.raises(ProtocolError):  # as it arrives over the network
        protocol.decode(codec.pack({"type": "agent_submission", **raw}), AgentSubmission)
    with pytest.raises(ValueError):
        PriorityArchive(4).add({}, 1.0, elite_id=bad)
    with pytest.raises(ValueError):
        RunConfig(run_id=bad)


def test_a_snapshot_that_cannot_be_written_does_not_end_the_service(tmp_path):
    service, bus, keys = _service(tmp_path)
    (tmp_path / "archive" / "archive.pdoa").mkdir()  # the atomic rename onto it fails
    assert bus.request(keys.archive_submit, _submission("kept", 3.0), SubmitReply).inserted
    service._last_snapshot = -1e9
    assert service.poll() is True  # the snapshot starts in the background; the loop goes on
    service.wait_for_snapshot()
    assert service.book.snapshot_failed and (tmp_path / "archive" / "archive.journal.prev").exists()
    assert bus.request(keys.archive_submit, _submission("also-kept", 4.0), SubmitReply).inserted
    service.ports.close()
    (tmp_path / "archive" / "archive.pdoa").rmdir()
    reopened = ArchiveBook(service.config.archive, tmp_path / "archive")  # from the journal alone
    assert {e.id for e in reopened.archive} == {"kept", "also-kept"}


def test_one_archive_per_run_directory(tmp_path):
    """The reproduced defect: a quick coordinator restart gave two archives writing one journal."""
    first, _, _ = _service(tmp_path)
    with pytest.raises(RunDirLocked, match=r"another archive \(pid \d+\) is using"):
        ArchiveService(first.config, tmp_path, LocalBus(), lock_wait_s=0.3)
    first.close()
    ArchiveService(first.config, tmp_path, LocalBus(), lock_wait_s=0.0).close()  # free once the first is gone


@pytest.mark.parametrize("shape", [[2.0, 3], [True, 3], [2, 1.5]])
def test_a_tensor_shape_of_floats_or_bools_is_refused(shape):
    # bytes for the shape read as ints, so that only the type of a dimension can refuse it
    data = np.zeros(int(np.prod([int(d) for d in shape])), np.float32).tobytes()
    raw = {"type": "state_sample", "learner": 0, "env_steps": 0,
           "obs": {"dtype": "float32", "shape": shape, "data": data}}
    with pytest.raises(ProtocolError):
        protocol.decode(codec.pack(raw), protocol.StateSample)
    with pytest.raises(codec.CodecError):
        codec.tensor_from_parts({"dtype": "float32", "shape": shape, "data": data})


def test_a_full_disk_acknowledges_nothing_keeps_serving_and_loses_nothing_acknowledged(tmp_path):
    """The reproduced defect: with no space left the archive exited 1 and the run died with it."""
    service, bus, keys = _service(tmp_path)
    assert bus.request(keys.archive_submit, _submission("before", 1.0), SubmitReply).inserted
    journal = service.book.journal
    real = journal._file
    journal._file = open("/dev/full", "ab")  # noqa: SIM115 (a real device that is always full)
    with pytest.raises(RefusedError, match="not stored"):
        bus.request(keys.archive_submit, _submission("during", 2.0), SubmitReply)
    real.close()
    assert {e.id for e in service.book.archive} == {"before"}  # nothing unacknowledged is held
    assert bus.request_json(keys.archive_stats)["num_elites"] == 1  # queries still served
    assert service.poll() is True
    # space again (the book reopened its journal on the real file): the retry is stored and kept
    assert bus.request(keys.archive_submit, _submission("during", 2.0), SubmitReply).inserted
    service.ports.close()
    reopened = ArchiveBook(service.config.archive, tmp_path / "archive")
    assert {e.id for e in reopened.archive} == {"before", "during"}


def test_the_submission_count_survives_a_restart(tmp_path):
    service, bus, keys = _service(tmp_path)
    for number in range(3):
        bus.request(keys.archive_submit, _submission(f"s{number}", float(number)), SubmitReply)
    service.close()
    again, bus, keys = _service(tmp_path)
    assert bus.request_json(keys.archive_stats)["num_submissions"] == 3
    again.close()


def test_a_background_snapshot_keeps_every_record_whatever_the_moment_of_a_crash(tmp_path):
    """Records acknowledged while a snapshot is being written land in the fresh journal; the moved
    journal goes only once the snapshot is on disk, and a start replays both."""
    service, bus, keys = _service(tmp_path)
    for name in ("a", "b"):
        bus.request(keys.archive_submit, _submission(name, 1.0), SubmitReply)
    book = service.book
    export = book.begin_snapshot()  # the serving thread's part; the writer has not run
    assert bus.request(keys.archive_submit, _submission("during", 2.0), SubmitReply).inserted
    # a crash before the snapshot reaches the disk: a start on a copy of the files as they are
    shutil.copytree(tmp_path / "archive", tmp_path / "crashed", ignore=shutil.ignore_patterns(".lock"))
    assert not (tmp_path / "crashed" / "archive.pdoa").exists()
    assert {e.id for e in ArchiveBook(book.config, tmp_path / "crashed").archive} == {"a", "b", "during"}
    book.write_snapshot(export)  # the writer's part
    assert not (tmp_path / "archive" / "archive.journal.prev").exists()  # the snapshot holds a and b now
    assert service.snapshot_in_background()
    service.wait_for_snapshot()
    service.ports.close()
    after = ArchiveBook(book.config, tmp_path / "archive")
    assert {e.id for e in after.archive} == {"a", "b", "during"}


def test_the_incremental_snapshot_is_byte_identical_to_a_full_one():
    from pdo.archive_service.persistence import IncrementalEncoder, document_from_export, encode_document

    archive, encoder = PriorityArchive(3), IncrementalEncoder()
    for number in range(5):  # the capacity of 3 evicts on merit as it goes
        archive.add({"state": {"w": np.full(2, number, np.float32)}}, float(number % 4), elite_id=f"e{number}")
        export = (archive.kind, *archive._export())
        assert encoder.encode(*export) == encode_document(document_from_export(*export)), number
    assert set(encoder._packed) == {e.id for e in archive}  # the evicted ones are dropped from the cache


def test_every_tensor_of_a_submission_is_held_to_the_schemas_bound(tmp_path):
    """The reproduced defect (issue 29): the archive checked names, shapes and dtypes only, so the
    64 KiB bound of rng.torch never applied; one 100 MiB rng.torch became the top elite."""
    service, bus, keys = _service(tmp_path)
    big = _submission("big", 1.0).model_copy(update={"state": {
        **_agent(), "rng.torch": protocol.WireTensor.from_array(np.zeros(1 << 20, np.uint8))}})
    with pytest.raises(RefusedError, match=r"'rng.torch' must be at most 65536 bytes"):
        bus.request(keys.archive_submit, big, SubmitReply)
    assert len(service.book.archive) == 0
    assert bus.request(keys.archive_submit, _submission("fits", 1.0), SubmitReply).inserted
    service.close()


def test_a_diversified_child_inherits_no_more_than_the_runs_layout(tmp_path):
    """The reproduced defect (issue 29): every child of that elite inherited its 100 MiB (104,862,126
    bytes a record); the archive directory grew to 3.4 GB in 3 minutes."""
    service, bus, keys = _service(tmp_path)
    service.book.schema, schema = None, service.book.schema  # an older build let the parent in
    bloated = {**_agent(), "rng.torch": protocol.WireTensor.from_array(np.zeros(1 << 20, np.uint8)),
               "extra": protocol.WireTensor.from_array(np.zeros(1 << 18, np.float32))}
    parent = _submission("parent", 1.0).model_copy(update={"state": bloated})
    assert bus.request(keys.archive_submit, parent, SubmitReply).inserted
    service.book.schema = schema
    handed = service.book.select(protocol.SelectRequest(mode="top", k=1, parts="policy")).elites[0]
    info = EliteInfo(id="child", fitness=2.0, origin="diversity")
    child = AgentSubmission(request_id="child", info=info, state=handed.state, parent="parent")
    assert bus.request(keys.archive_submit, child, SubmitReply).inserted
    stored = service.book.archive.get("child").agent["state"]
    schema.check_state(stored)  # a whole agent of the run's layout
    assert "extra" not in stored and "rng.torch" not in stored
    assert sum(a.nbytes for a in stored.values()) <= sum(np.asarray(a).nbytes for a in schema.example().values())
    service.close()
