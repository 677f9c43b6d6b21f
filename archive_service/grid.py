"""MAP-Elites grid archive: one elite per cell of a uniform grid over the descriptor space."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .base import Archive
from .elite import Elite
from .validation import check_descriptor, check_ranges

#: Added to the scaled coordinate before flooring, exactly as pyribs' GridArchive does
#: (``epsilon=1e-6``): a value a rounding error below a bin edge lands in the upper bin.
INDEX_EPSILON = 1e-6


class GridArchive(Archive, kind="grid"):
    """MAP-Elites archive over a ``D``-dimensional behaviour descriptor.

    Args:
        dims: cells per descriptor dimension, ``D`` positive ints.
        ranges: ``D`` pairs ``(low, high)``, ``low < high``, finite.
        qd_offset: subtracted from each fitness in the QD score.

    Dimension ``i`` is cut into ``dims[i]`` equal bins over ``[low, high]``. A descriptor outside
    the ranges is clipped into the edge cells, and a value exactly at ``high`` belongs to the
    last cell. Cells are numbered row-major (C order, as ``np.ravel_multi_index``).

    Insertion rule of :meth:`add` (``descriptor`` of shape ``(len(dims),)`` is required): the
    agent enters when its cell is empty, or replaces the cell's elite when its fitness is
    STRICTLY greater; on a tie the incumbent stays (as in pyribs).
    """

    def __init__(
        self, dims: Sequence[int], ranges: Sequence[tuple[float, float]], qd_offset: float = 0.0
    ) -> None:
        super().__init__(qd_offset)
        self._dims, self._ranges = check_ranges(dims, ranges)
        self._dims_array = np.array(self._dims, dtype=np.int64)
        self._low = np.array([r[0] for r in self._ranges], dtype=np.float64)
        self._high = np.array([r[1] for r in self._ranges], dtype=np.float64)
        self._cells: dict[int, str] = {}  # flat cell index -> id of the elite in it

    # ------------------------------------------------------------------ geometry

    @property
    def dims(self) -> tuple[int, ...]:
        return self._dims

    @property
    def ranges(self) -> tuple[tuple[float, float], ...]:
        return self._ranges

    @property
    def num_cells(self) -> int:
        return math.prod(self._dims)

    def grid_index(self, descriptor: Any) -> tuple[int, ...]:
        """Per-dimension bin indices of ``descriptor`` (shape ``(D,)``); ValueError if invalid."""
        desc = check_descriptor(descriptor)
        self._check_descriptor(desc)
        return self._grid_index(desc)

    def index_of(self, descriptor: Any) -> int:
        """Flat (row-major) cell index of ``descriptor``, in ``[0, num_cells)``."""
        return int(np.ravel_multi_index(self.grid_index(descriptor), self._dims))

    def elite_in_cell(self, cell: int) -> Elite | None:
        """The elite in flat cell ``cell``, or None when the cell is empty."""
        elite_id = self._cells.get(cell)
        return None if elite_id is None else self._elites[elite_id]

    def _grid_index(self, desc: tuple[float, ...]) -> tuple[int, ...]:
        # Clipping first (rather than clipping the indices afterwards, as pyribs does) keeps
        # huge descriptors from overflowing the integer cast; inside the ranges the float
        # arithmetic is pyribs' own, so both agree bin for bin.
        x = np.clip(np.asarray(desc, dtype=np.float64), self._low, self._high)
        scaled = (self._dims_array * (x - self._low) + INDEX_EPSILON) / (self._high - self._low)
        return tuple(int(i) for i in np.minimum(scaled.astype(np.int64), self._dims_array - 1))

    # ------------------------------------------------------------------ Archive hooks

    @property
    def params(self) -> dict[str, Any]:
        return {
            "dims": list(self._dims),
            "ranges": [list(r) for r in self._ranges],
            "qd_offset": self._qd_offset,
        }

    def _num_slots(self) -> int:
        return self.num_cells

    def _check_descriptor(self, descriptor: tuple[float, ...] | None) -> None:
        if descriptor is None:
            raise ValueError(f"a GridArchive needs a descriptor of length {len(self._dims)}")
        if len(descriptor) != len(self._dims):
            raise ValueError(f"descriptor has length {len(descriptor)}, the grid has {len(self._dims)} dims")

    def _cell_of(self, descriptor: tuple[float, ...] | None) -> int | None:
        assert descriptor is not None  # _check_descriptor ran first
        return int(np.ravel_multi_index(self._grid_index(descriptor), self._dims))

    def _admit(self, elite: Elite, seq: int) -> tuple[bool, str | None]:
        assert elite.cell is not None
        incumbent = self._cells.get(elite.cell)
        if incumbent is not None and not elite.fitness > self._elites[incumbent].fitness:
            return False, None
        self._cells[elite.cell] = elite.id
        return True, incumbent

    def _ordered_ids(self) -> list[str]:
        return [self._cells[c] for c in sorted(self._cells)]

    def _clear_storage(self) -> None:
        self._cells.clear()
