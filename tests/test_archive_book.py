"""The archive service's logic without transport: replies, stored states, idempotency, replay."""

import numpy as np
import pytest

from pdo.archive_service import book as book_module
from pdo.archive_service.book import ArchiveBook
from pdo.config import GridArchiveConfig, PriorityArchiveConfig
from pdo.wire import frame, protocol
from pdo.wire.protocol import AgentSubmission, EliteInfo, ErrorReply, SelectRequest


def _submission(name: str, fitness: float, descriptor=None, seed: int = 0) -> tuple[AgentSubmission, dict]:
    rng = np.random.default_rng(seed)
    arrays = {"policy.w": rng.standard_normal((4, 3)).astype(np.float32), "steps": np.array(seed, np.int64)}
    info = EliteInfo(id=name, fitness=fitness, descriptor=descriptor, origin="reward", learner=0, step=seed)
    return AgentSubmission(request_id=name, info=info, state=protocol.tensor_dict(arrays)), arrays


def _assert_state(book: ArchiveBook, name: str, arrays: dict) -> None:
    stored = book.archive.get(name).agent["state"]
    assert set(stored) == set(arrays)
    for key, array in arrays.items():
        np.testing.assert_array_equal(stored[key], array)


def test_batch_replies_store_admitted_states_only(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=2), tmp_path)
    batch = [_submission(f"a{i}", fitness, seed=i) for i, fitness in enumerate([1.0, 3.0, 0.5, 2.0])]
    replies = book.submit_many([s for s, _ in batch])
    assert [r.inserted for r in replies] == [True, True, False, True]
    assert [r.request_id for r in replies] == ["a0", "a1", "a2", "a3"]
    assert sorted(e.id for e in book.archive) == ["a1", "a3"]  # a0 was evicted by a3
    for name, arrays in (("a1", batch[1][1]), ("a3", batch[3][1])):
        _assert_state(book, name, arrays)
    assert book.stats().num_submissions == 4
    book.close()


def test_retried_submissions_get_the_same_answer_and_count_once(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=1), tmp_path)
    best, _ = _submission("best", 5.0)
    worse, _ = _submission("worse", 1.0)
    first = book.submit_many([best, worse])
    again = book.submit_many([best, worse])
    assert [r.inserted for r in first] == [r.inserted for r in again] == [True, False]
    assert len(book.archive) == 1 and book.stats().num_submissions == 2
    book.close()


def test_rejections_are_remembered_up_to_a_bound(tmp_path, monkeypatch):
    monkeypatch.setattr(book_module, "REJECTED_REMEMBERED", 3)
    book = ArchiveBook(PriorityArchiveConfig(capacity=1), tmp_path)
    book.submit_many([_submission("best", 5.0)[0]] + [_submission(f"r{i}", 1.0)[0] for i in range(5)])
    assert list(book._rejected) == ["r2", "r3", "r4"]  # the newest three; the set does not grow for ever
    book.close()


def test_a_batch_that_cannot_be_journaled_forgets_its_rejections(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=1), tmp_path)
    real = book.journal._file
    book.journal._file = open("/dev/full", "ab")  # noqa: SIM115 (a real device that is always full)
    replies = book.submit_many([_submission("a", 2.0)[0], _submission("b", 1.0)[0]])  # b loses to a
    real.close()
    assert all(isinstance(r, ErrorReply) for r in replies) and len(book.archive) == 0
    # nothing of the batch was acknowledged: b alone is judged afresh, not answered from memory
    assert book.submit_many([_submission("b", 1.0)[0]])[0].inserted
    book.close()


def test_acknowledged_elites_survive_a_crash_through_the_journal(tmp_path):
    config = GridArchiveConfig(dims=[4], ranges=[(0.0, 1.0)])
    book = ArchiveBook(config, tmp_path)
    submissions = [_submission(f"g{i}", float(i), descriptor=[i / 4 + 0.1], seed=i) for i in range(3)]
    assert all(r.inserted for r in book.submit_many([s for s, _ in submissions]))
    book.journal.close()  # a crash: no snapshot, only what was fsynced before the replies
    restored = ArchiveBook(config, tmp_path)
    assert sorted(e.id for e in restored.archive) == ["g0", "g1", "g2"]
    for (submission, arrays) in submissions:
        _assert_state(restored, submission.request_id, arrays)
        assert restored.archive.get(submission.request_id).descriptor == pytest.approx(submission.info.descriptor)
    restored.close()  # a clean stop snapshots and empties the journal
    assert (tmp_path / "archive.journal").stat().st_size == 0
    reopened = ArchiveBook(config, tmp_path)
    assert sorted(e.id for e in reopened.archive) == ["g0", "g1", "g2"]
    _assert_state(reopened, "g2", submissions[2][1])
    reopened.close()


def test_selected_elites_carry_the_submitted_state(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=3), tmp_path)
    submissions = [_submission(f"s{i}", float(i), seed=i) for i in range(3)]
    book.submit_many([s for s, _ in submissions])
    top = book.select(SelectRequest(mode="top", k=2))
    assert [e.info.id for e in top.elites] == ["s2", "s1"]
    np.testing.assert_array_equal(top.elites[0].state["policy.w"].to_numpy(), submissions[2][1]["policy.w"])
    wire = protocol.decode(protocol.encode(top))  # what the diversifier receives
    np.testing.assert_array_equal(wire.elites[1].state["steps"].to_numpy(), submissions[1][1]["steps"])
    book.close()


def test_a_bad_submission_is_refused_alone_and_changes_nothing(tmp_path):
    book = ArchiveBook(GridArchiveConfig(dims=[4], ranges=[(0.0, 1.0)]), tmp_path)
    no_descriptor, _ = _submission("bad", 1.0)  # a grid needs a descriptor
    wrong_length, _ = _submission("bad2", 1.0, descriptor=[0.1, 0.2])
    good, arrays = _submission("good", 2.0, descriptor=[0.3])
    replies = book.submit_many([no_descriptor, good, wrong_length])
    assert isinstance(replies[0], ErrorReply) and "bad" in replies[0].error and "descriptor" in replies[0].error
    assert isinstance(replies[2], ErrorReply)
    assert replies[1].inserted
    assert [e.id for e in book.archive] == ["good"] and book.stats().num_submissions == 1
    _assert_state(book, "good", arrays)
    book.journal.close()
    assert [e.id for e in ArchiveBook(book.config, tmp_path).archive] == ["good"]  # only it was journaled


def test_stats_reply_carries_the_raw_and_the_offset_qd_score(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=4, qd_offset=-2001.0), tmp_path)
    book.submit_many([_submission("a", -5.0, seed=0)[0], _submission("b", 12.0, seed=1)[0]])
    reply = protocol.decode(protocol.encode(book.stats()), protocol.ArchiveStatsReply)
    # fixed offset: (-5 + 2001) + (12 + 2001); the archive's minimum (-5) as the offset: 0 + 17
    assert (reply.qd_score, reply.qd_score_raw, reply.qd_offset, reply.qd_score_min) == (4009.0, 7.0, -2001.0, 17.0)
    shown = protocol.from_json(protocol.to_json(reply), protocol.ArchiveStatsReply)
    assert (shown.qd_score_raw, shown.qd_offset, shown.qd_score_min) == (7.0, -2001.0, 17.0)
    # a reply without the fields added later (a sender of an older version) decodes; they are None
    old = frame.read_frame(protocol.encode(reply))
    del old["qd_score_raw"], old["qd_offset"], old["qd_score_min"]
    legacy = protocol.decode(frame.write_frame(old), protocol.ArchiveStatsReply)
    assert (legacy.qd_score, legacy.qd_score_raw, legacy.qd_offset, legacy.qd_score_min) == (4009.0, None, None, None)
    book.close()


def test_the_qd_score_offset_by_the_archives_minimum_by_hand():
    """The footnote's 'offset by minimum rewards across all agents in the archive', read from the data."""
    from pdo.archive_service.stats import compute_stats

    def stats(fitnesses, offset=-2001.0):
        return compute_stats(fitnesses, slots=10, qd_offset=offset, num_adds=0, num_inserted=0)

    # min -30: (10 + 30) + (-30 + 30) + (250 + 30) + (-4 + 30) = 40 + 0 + 280 + 26
    s = stats([10.0, -30.0, 250.0, -4.0])
    assert s.qd_score_min == 346.0 and s.qd_score == 226.0 + 4 * 2001.0
    assert stats([7.5]).qd_score_min == 0.0 and stats([]).qd_score_min == 0.0  # one elite, or none: nothing above min
    # unlike the fixed offset it is data-dependent: a new low elite raises every other elite's share
    assert stats([10.0, -30.0, 250.0, -4.0, -100.0]).qd_score_min == 346.0 + 4 * 70.0
    assert stats([1.0, 2.0], offset=1e6).qd_score_min == 1.0  # and it ignores archive.qd_offset
