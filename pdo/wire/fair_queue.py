"""Fair sharing of one serving thread between askers (pure: no transport, no threads, no clock of its own).

Issue 29, item 5: logged in as learner-0, 100 selects (top, k = 64, full states) held the next
submission's acknowledgement for 12.8 s. The queue was unbounded, single queries were answered
before the submission batch, and queries whose asker had given up were still computed. So here:

* every asker (the sender its key names, :func:`pdo.wire.identity.asker_of_key`) has a queue of its
  own, bounded (``per_asker``): a query beyond the bound is refused at once and costs nothing;
* a poll takes every batched entry first (submissions are never behind selects), then single
  queries round-robin across askers under a count and a time budget, and ends early once a
  batched entry waits. At least one single query is answered per poll, so neither kind starves;
* a single query older than ``max_age_s`` (its asker's timeout has passed) comes back as expired,
  to be finished uncomputed;
* :class:`Buckets` holds what queries may cost per identity (elite states handed out).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class FairLimits:
    """None: no limit (the coordinator's queries; the archive's come from ``archive.queries``)."""

    per_asker: int | None = None  # single queries queued per asker; beyond: refused at once ("busy")
    poll_queries: int | None = None  # single queries answered per poll
    poll_budget_s: float | None = None  # time for single queries per poll, once one is answered
    max_age_s: float | None = None  # older: its asker has given up, finished uncomputed
    max_population: int | None = None  # learner indices with a queue of their own; others are anonymous


class Scheduler(Generic[T]):
    """Batched entries and per-asker queues of single ones; the caller holds a lock around it."""

    def __init__(self, limits: FairLimits | None = None) -> None:
        self.limits = limits or FairLimits()
        self._batch: list[T] = []
        self._singles: OrderedDict[Hashable, deque[tuple[float, T]]] = OrderedDict()  # in round-robin order

    def offer(self, asker: Hashable, item: T, now: float) -> bool:
        """Queue a single query; False (queue nothing) when ``asker`` already has ``per_asker`` queued."""
        bound = self.limits.per_asker
        if bound is not None and self.queued(asker) >= bound:
            return False
        self._singles.setdefault(asker, deque()).append((now, item))
        return True

    def offer_batch(self, item: T) -> None:
        self._batch.append(item)

    def pending(self) -> bool:
        return bool(self._batch or self._singles)

    def queued(self, asker: Hashable) -> int:
        return len(self._singles.get(asker, ()))

    def take_batch(self) -> list[T]:
        """Every batched entry queued so far: the first thing each poll answers."""
        batch, self._batch = self._batch, []
        return batch

    def take_single(self, now: float, answered: int, started: float) -> tuple[T | None, list[T]]:
        """The next single query of this poll, the askers in turn (None: none queued, or the poll's share
        is spent), and the queries found expired on the way. ``answered``: single queries this poll has
        answered so far, since ``started``."""
        expired: list[T] = []
        if not self._may_answer(now, answered, started):
            return None, expired
        max_age = self.limits.max_age_s
        while self._singles:
            asker, queue = next(iter(self._singles.items()))
            arrived, item = queue.popleft()
            if queue:
                self._singles.move_to_end(asker)
            else:
                del self._singles[asker]
            if max_age is not None and now - arrived > max_age:
                expired.append(item)
                continue
            return item, expired
        return None, expired

    def _may_answer(self, now: float, answered: int, started: float) -> bool:
        if answered == 0:
            return True  # one a poll whatever waits: single queries always move
        limits = self.limits
        return not (self._batch
                    or (limits.poll_queries is not None and answered >= limits.poll_queries)
                    or (limits.poll_budget_s is not None and now - started >= limits.poll_budget_s))

    def drain(self) -> list[T]:
        """Everything still queued, batched and single (at close)."""
        items = self.take_batch()
        for queue in self._singles.values():
            items.extend(item for _, item in queue)
        self._singles.clear()
        return items


class Buckets:
    """A token bucket per identity: ``capacity`` units, refilled at ``capacity`` per ``window_s``.

    A cost above ``capacity`` is never admitted. The caller bounds the identities (one per asker)."""

    def __init__(self, capacity: float, window_s: float) -> None:
        if capacity <= 0 or window_s <= 0:
            raise ValueError(f"a bucket needs capacity > 0 and window_s > 0, got {capacity}, {window_s}")
        self.capacity, self.window_s = float(capacity), float(window_s)
        self._tokens: dict[Hashable, tuple[float, float]] = {}  # identity -> (tokens, when counted)

    def left(self, who: Hashable, now: float) -> float:
        tokens, when = self._tokens.get(who, (self.capacity, now))
        return min(self.capacity, tokens + max(0.0, now - when) * self.capacity / self.window_s)

    def take(self, who: Hashable, cost: float, now: float) -> bool:
        """Spend ``cost`` of ``who``'s tokens; False (spend nothing) when it has fewer left."""
        tokens = self.left(who, now)
        if cost > tokens:
            return False
        self._tokens[who] = (tokens - cost, now)
        return True
