"""The archive's fair scheduler and budgets, without transport (pdo/wire/fair_queue.py; issue 29, item 5)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.wire import identity
from pdo.wire.fair_queue import Buckets, FairLimits, Scheduler
from pdo.wire.keys import RunKeys

KEYS = RunKeys("r")


def _served(scheduler: Scheduler, now: float = 0.0) -> list:
    """One poll's single queries, with no time passing and nothing arriving."""
    out, answered = [], 0
    while True:
        item, _ = scheduler.take_single(now, answered, now)
        if item is None:
            return out
        out.append(item)
        answered += 1


def test_an_asker_beyond_its_bound_is_refused_and_the_others_are_not():
    scheduler = Scheduler(FairLimits(per_asker=2))
    assert scheduler.offer("learner/0", "a", 0.0) and scheduler.offer("learner/0", "b", 0.0)
    assert not scheduler.offer("learner/0", "c", 0.0)  # refused: nothing queued for it
    assert scheduler.queued("learner/0") == 2
    assert scheduler.offer("learner/1", "x", 0.0) and scheduler.offer(identity.ANONYMOUS, "t", 0.0)


def test_single_queries_are_taken_in_turn_per_asker():
    scheduler = Scheduler()
    for i in range(5):
        scheduler.offer("flooder", f"f{i}", 0.0)
    scheduler.offer("b", "b0", 0.0)
    scheduler.offer("b", "b1", 0.0)
    scheduler.offer("c", "c0", 0.0)
    assert _served(scheduler) == ["f0", "b0", "c0", "f1", "b1", "f2", "f3", "f4"]


def test_batched_entries_come_first_and_end_a_polls_single_queries():
    scheduler = Scheduler(FairLimits(poll_queries=10))
    scheduler.offer("flooder", "s0", 0.0)
    scheduler.offer("flooder", "s1", 0.0)
    scheduler.offer_batch("submit")
    assert scheduler.take_batch() == ["submit"] and scheduler.take_batch() == []
    assert scheduler.take_single(0.0, 0, 0.0)[0] == "s0"
    scheduler.offer_batch("late submit")  # arrives while the poll answers single queries
    assert scheduler.take_single(0.0, 1, 0.0) == (None, [])  # the poll ends: the submission is next
    assert scheduler.take_batch() == ["late submit"]
    assert scheduler.take_single(0.0, 0, 0.0)[0] == "s1"  # a single query moves in every poll


def test_a_poll_answers_single_queries_under_its_count_and_time_budget():
    scheduler = Scheduler(FairLimits(poll_queries=2, poll_budget_s=0.05))
    for i in range(6):
        scheduler.offer(i % 3, i, 0.0)
    assert scheduler.take_single(0.0, 0, 0.0)[0] == 0
    assert scheduler.take_single(0.01, 1, 0.0)[0] == 1
    assert scheduler.take_single(0.02, 2, 0.0) == (None, [])  # the count
    assert scheduler.take_single(10.0, 0, 10.0)[0] == 2  # a new poll: at least one, whatever the time
    assert scheduler.take_single(10.06, 1, 10.0) == (None, [])  # the time


def test_a_query_older_than_max_age_comes_back_expired_uncomputed():
    scheduler = Scheduler(FairLimits(max_age_s=30.0))
    scheduler.offer("a", "old", 0.0)
    scheduler.offer("b", "older", 0.0)
    scheduler.offer("a", "fresh", 25.0)
    assert scheduler.take_single(31.0, 0, 31.0) == ("fresh", ["old", "older"])
    assert not scheduler.pending()


def test_a_bucket_spends_refills_over_its_window_and_never_admits_more_than_its_capacity():
    buckets = Buckets(capacity=64, window_s=10.0)
    assert buckets.take("learner/0", 64, 0.0)
    assert not buckets.take("learner/0", 1, 0.0)  # spent; nothing taken
    assert buckets.take("learner/1", 64, 0.0)  # another identity's own
    assert buckets.left("learner/0", 5.0) == pytest.approx(32.0)
    assert not buckets.take("learner/0", 33, 5.0) and buckets.take("learner/0", 32, 5.0)
    assert buckets.left("learner/0", 1e6) == 64.0  # full again, not more
    assert not buckets.take("learner/2", 65, 0.0)
    with pytest.raises(ValueError, match="capacity > 0"):
        Buckets(0, 1.0)


def test_the_asker_is_the_sender_its_key_names():
    assert identity.asker_of_key(KEYS.archive_select_from("learner", 3), 64) == "learner/3"
    assert identity.asker_of_key(KEYS.archive_elite_from("e1", "learner", 2), 64) == "learner/2"
    assert identity.asker_of_key(KEYS.archive_select_from("diversifier"), 64) == "diversifier/0"
    assert identity.asker_of_key(KEYS.archive_select_from("coordinator"), 64) == "coordinator/0"
    assert identity.sender_of_key(KEYS.archive_elite_from("learner", "learner", 1)) == ("learner", 1)
    # tools' bare keys, made-up roles and indices no run has share the anonymous queue
    for key in (KEYS.archive_select, KEYS.archive_elite("e1"), KEYS.archive_elites, f"{KEYS.archive_select}/x/0",
                f"{KEYS.archive_select}/diversifier/5", KEYS.archive_select_from("learner", 64),
                f"{KEYS.archive_select}/learner/\u00b2", f"{KEYS.archive_select}/learner/1/extra"):
        assert identity.asker_of_key(key, 64) == identity.ANONYMOUS, key


_ops = st.lists(st.one_of(
    st.tuples(st.just("single"), st.integers(0, 4)),  # a query from asker i arrives
    st.tuples(st.just("batch"), st.just(0)),  # a submission arrives
    st.tuples(st.just("poll"), st.integers(0, 3)),  # a poll begins; its single queries take this many ticks each
), max_size=120)


@settings(max_examples=300, deadline=None)
@given(ops=_ops, per_asker=st.integers(1, 4), poll_queries=st.integers(1, 5), arrivals=st.data())
def test_no_asker_is_ever_above_its_bound_and_a_batch_entry_is_served_in_the_poll_after_it_arrives(
        ops, per_asker, poll_queries, arrivals):
    """Arrivals may come while a poll answers its single queries (drawn between every two); the invariants:
    no asker ever has more than ``per_asker`` queued, a batch entry is served by the next poll to begin,
    a poll answers at most ``poll_queries`` single queries and at least one while any is queued, and
    every single query is answered, refused or expired exactly once."""
    limits = FairLimits(per_asker=per_asker, poll_queries=poll_queries, poll_budget_s=5.0, max_age_s=20.0)
    scheduler, clock, ids = Scheduler(limits), 0.0, iter(range(10**9))
    offered, refused, answered, expired, waiting_batch = set(), set(), [], [], []

    def arrive(kind: str, asker: int) -> None:
        if kind == "batch":
            item = ("batch", next(ids))
            scheduler.offer_batch(item)
            waiting_batch.append(item)
            return
        item = ("single", next(ids))
        offered.add(item)
        if not scheduler.offer(asker, item, clock):
            refused.add(item)
        assert all(scheduler.queued(a) <= per_asker for a in range(5))

    for kind, value in ops:
        if kind != "poll":
            arrive(kind, value)
            continue
        batch = scheduler.take_batch()
        assert batch == waiting_batch  # everything that arrived before this poll, and nothing else
        waiting_batch.clear()
        served, started = 0, clock
        had_single = any(scheduler.queued(a) for a in range(5))
        while True:
            item, old = scheduler.take_single(clock, served, started)
            expired.extend(old)
            if item is None:
                break
            assert not waiting_batch  # a submission waiting ends the poll's single queries: it is next
            answered.append(item)
            served += 1
            clock += value
            for _ in range(arrivals.draw(st.integers(0, 2), label="arrivals during the poll")):
                arrive(*arrivals.draw(st.sampled_from([("single", 0), ("single", 1), ("batch", 0)])))
        assert served <= poll_queries
        assert served >= 1 or not had_single or expired
        clock += 1.0
    rest = scheduler.drain()
    singles = answered + expired + [item for item in rest if item[0] == "single"]
    assert len(singles) == len(set(singles)) and set(singles) | refused == offered and not set(singles) & refused
