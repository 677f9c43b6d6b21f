"""Fitness priority queue: keeps the ``capacity`` fittest agents seen."""

from __future__ import annotations

import heapq
from typing import Any

from .base import Archive
from .elite import Elite
from .validation import check_int


class PriorityArchive(Archive, kind="priority"):
    """The ``capacity`` best agents by fitness, as a min-heap on ``(fitness, sequence)``.

    Args:
        capacity: maximum number of elites, >= 1.
        qd_offset: subtracted from each fitness in the QD score.
        descriptor_dim: required descriptor length, or None to let the first ``add`` that
            carries a descriptor fix it. Descriptors are optional metadata here; once the
            length is fixed it stays fixed (``clear()`` keeps it; files record it).

    Insertion rule of :meth:`add`: below capacity every agent enters. A full queue rejects an
    agent whose fitness is ``<=`` its current worst; otherwise the worst is evicted, and among
    several elites of equal worst fitness the oldest inserted goes first.
    """

    def __init__(self, capacity: int, qd_offset: float = 0.0, *, descriptor_dim: int | None = None) -> None:
        super().__init__(qd_offset)
        self._capacity = check_int(capacity, "capacity", minimum=1)
        self._descriptor_dim = (
            None if descriptor_dim is None else check_int(descriptor_dim, "descriptor_dim", minimum=1)
        )
        # Root = the next to go: lowest fitness, and among equal fitness the oldest insertion.
        self._heap: list[tuple[float, int, str]] = []

    @property
    def capacity(self) -> int:
        return self._capacity

    @property
    def descriptor_dim(self) -> int | None:
        """The fixed descriptor length, or None while no descriptor has been seen."""
        return self._descriptor_dim

    # ------------------------------------------------------------------ Archive hooks

    @property
    def params(self) -> dict[str, Any]:
        return {
            "capacity": self._capacity,
            "qd_offset": self._qd_offset,
            "descriptor_dim": self._descriptor_dim,
        }

    def _num_slots(self) -> int:
        return self._capacity

    def _check_descriptor(self, descriptor: tuple[float, ...] | None) -> None:
        if (
            descriptor is not None
            and self._descriptor_dim is not None
            and len(descriptor) != self._descriptor_dim
        ):
            raise ValueError(
                f"descriptor has length {len(descriptor)}, "
                f"this archive's descriptors have {self._descriptor_dim}"
            )

    def _cell_of(self, descriptor: tuple[float, ...] | None) -> int | None:
        return None

    def _admit(self, elite: Elite, seq: int) -> tuple[bool, str | None]:
        if elite.descriptor is not None and self._descriptor_dim is None:
            self._descriptor_dim = len(elite.descriptor)  # the first valid add fixes it, kept or not
        entry = (elite.fitness, seq, elite.id)
        if len(self._heap) < self._capacity:
            heapq.heappush(self._heap, entry)
            return True, None
        if elite.fitness <= self._heap[0][0]:
            return False, None
        return True, heapq.heapreplace(self._heap, entry)[2]

    def _ordered_ids(self) -> list[str]:
        return [entry[2] for entry in sorted(self._heap, key=lambda t: (-t[0], t[1]))]

    def _clear_storage(self) -> None:
        self._heap.clear()
