"""Summary statistics of an archive, computed from its elites."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class ArchiveStats:
    """A snapshot of an archive's contents.

    Attributes:
        num_elites: number of elites held.
        coverage: ``num_elites / num_cells_or_capacity``, in [0, 1].
        qd_score: sum over elites of ``fitness - qd_offset`` (0.0 when empty); the paper's
            QD-score when ``qd_offset`` is the lowest possible fitness (every elite counts positively).
        qd_score_raw: sum over elites of ``fitness`` (0.0 when empty).
        qd_offset: the offset subtracted per elite in ``qd_score``.
        qd_score_min: sum over elites of ``fitness - min fitness`` (0.0 when empty): the paper's
            footnote, "offset by minimum rewards across all agents in the archive", read as an
            offset taken from the archive itself rather than fixed in advance. It moves with the
            archive's worst elite: a new lowest elite raises every other elite's term, and the
            eviction of the lowest (a priority queue's) lowers them.
        max_fitness, min_fitness, mean_fitness: over the elites held; None when empty.
        num_cells_or_capacity: grid cell count, or priority queue capacity.
        num_adds: valid ``add`` calls since construction or ``clear()`` (rejected inputs that
            raised ValueError are not counted).
        num_inserted: of those, how many entered the archive.
    """

    num_elites: int
    coverage: float
    qd_score: float
    qd_score_raw: float
    qd_offset: float
    qd_score_min: float
    max_fitness: float | None
    min_fitness: float | None
    mean_fitness: float | None
    num_cells_or_capacity: int
    num_adds: int
    num_inserted: int

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (JSON-ready: ints, floats and None only)."""
        return dataclasses.asdict(self)


def _sum(values: Sequence[float]) -> float:
    """``math.fsum``, which raises OverflowError past the float range; then the plain, infinite, sum.
    Stats must never raise: the archive's bounds keep real runs far below that range."""
    try:
        return math.fsum(values)
    except OverflowError:
        return sum(values)


def compute_stats(
    fitnesses: Sequence[float], *, slots: int, qd_offset: float, num_adds: int, num_inserted: int
) -> ArchiveStats:
    """Build :class:`ArchiveStats` from the fitnesses of the elites held.

    ``math.fsum`` keeps the sums exact up to the final rounding, so the result does not depend
    on the order elites are stored in and does not drift over a long run (it is recomputed,
    not maintained incrementally).
    """
    n, raw = len(fitnesses), _sum(fitnesses)
    low = min(fitnesses) if n else 0.0
    return ArchiveStats(
        num_elites=n,
        coverage=n / slots,
        qd_score=_sum([f - qd_offset for f in fitnesses]),
        qd_score_raw=raw,
        qd_offset=qd_offset,
        qd_score_min=_sum([f - low for f in fitnesses]),
        max_fitness=max(fitnesses) if n else None,
        min_fitness=low if n else None,
        mean_fitness=raw / n if n else None,
        num_cells_or_capacity=slots,
        num_adds=num_adds,
        num_inserted=num_inserted,
    )
