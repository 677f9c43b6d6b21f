"""The join book: reservations of joining workers expire, and no host or flood holds many (pure)."""

from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.coordinator.joins import JoinBook


def test_a_reservation_lasts_until_the_token_or_hold_s():
    book = JoinBook(hold_s=20.0, per_host=2, pending_max=8)
    book.reserve(("learner", 2), "a", now=0.0)
    assert book.reserved(now=19.9) == {("learner", 2)}
    assert book.reserved(now=20.0) == set()  # the worker never came up: the index is free again
    book.reserve(("learner", 3), "a", now=30.0)
    book.confirm(("learner", 3))  # its token appeared: liveliness says busy from now on
    assert book.reserved(now=30.1) == set()


def test_a_host_waits_for_its_own_joins_and_is_told_how_long():
    book = JoinBook(hold_s=20.0, per_host=2, pending_max=8)
    assert book.refusal("a", now=0.0) is None
    book.reserve(("learner", 0), "a", now=0.0)
    book.reserve(("learner", 1), "a", now=5.0)
    reason, wait = book.refusal("a", now=6.0)
    assert "2 joins from a" in reason and wait == 14.0  # the oldest expires at 20 s
    assert book.refusal("b", now=6.0) is None  # another host is not held up
    assert book.refusal("a", now=20.0) is None


def test_the_run_holds_at_most_pending_max_unconfirmed_joins():
    book = JoinBook(hold_s=20.0, per_host=2, pending_max=3)
    for index, host in enumerate("abc"):
        book.reserve(("learner", index), host, now=float(index))
    reason, wait = book.refusal("d", now=3.0)
    assert "3 joins are still starting up" in reason and wait == 17.0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 63), st.sampled_from("abcdefgh"), st.floats(0, 5), st.booleans()),
                max_size=200))
def test_a_flood_never_holds_more_than_the_bounds_nor_for_longer_than_hold_s(joins):
    """Whatever the order of joins, hosts and confirmations: what is held stays within the bounds."""
    book, now, hold = JoinBook(hold_s=2.0, per_host=2, pending_max=5), 0.0, 2.0
    reserved_at = {}
    for index, host, step, confirmed in joins:
        now += step
        if book.refusal(host, now) is None:
            book.reserve(("learner", index), host, now)
            reserved_at[("learner", index)] = now
        if confirmed:
            book.confirm(("learner", index))
        held = book.reserved(now)
        assert len(held) <= 5
        assert all(now - reserved_at[actor] < hold for actor in held)
