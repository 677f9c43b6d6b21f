"""Each identity's budget of elite states at the archive (issue 29, item 5).

What a select or an elite fetch would hand out is charged to its asker (the sender its key names,
pdo/wire/identity.py) before anything is computed; over budget, the query is refused with the reason.
A query for ids only (``parts: info``) carries no tensors and costs nothing; its compute is held
by the per-asker queue bound and the serving loop's budget (pdo/wire/fair_queue.py)."""

from __future__ import annotations

import time

from pdo.config import ArchiveQueriesConfig
from pdo.wire import identity
from pdo.wire.fair_queue import Buckets
from pdo.wire.protocol import SelectRequest


def select_cost(request: SelectRequest, held: int) -> int:
    """Elite states a select hands out: at most ``held``, the archive's size; none for ``parts: info``."""
    return 0 if request.parts == "info" else min(request.k, held)


class QueryBudget:
    """A token bucket of elite states per identity (``archive.queries.select_states`` per ``select_window_s``)."""

    def __init__(self, config: ArchiveQueriesConfig, max_population: int) -> None:
        self.config, self.max_population = config, max_population
        self._buckets = Buckets(config.select_states, config.select_window_s)
        self.refused = 0  # queries refused over budget

    def charge(self, key: str, states: int, now: float | None = None) -> None:
        """Spend ``states`` of the budget of the asker ``key`` names; ValueError (answered as an error,
        nothing computed or spent) over it. The bare keys of tools and the viewer are not budgeted
        (``pdo archive export`` fetches every elite); with the run's ACL no learner may use them."""
        who = identity.asker_of_key(key, self.max_population)
        if states == 0 or who == identity.ANONYMOUS:
            return
        if states > self.config.states_per_select:  # one select must not hold the serving thread for seconds
            self.refused += 1
            raise ValueError(f"over budget: {who} asked for {states} elite states in one select, at most "
                             f"{self.config.states_per_select} (archive.queries.states_per_select)")
        now = time.monotonic() if now is None else now
        if not self._buckets.take(who, states, now):
            self.refused += 1
            left, config = int(self._buckets.left(who, now)), self.config
            raise ValueError(f"over budget: {who} asked for {states} elite state(s), {left} left of "
                             f"{config.select_states} per {config.select_window_s:g} s (archive.queries.select_states)")
