"""GridArchive specifics: construction, cell geometry, the MAP-Elites insertion rule."""

from __future__ import annotations

import numpy as np
import pytest

from pdo.archive_service import GridArchive


@pytest.mark.parametrize(
    ("dims", "ranges", "match"),
    [
        ((3, 4), ((0, 1),), "same length"),
        ((3,), ((0, 1), (0, 1)), "same length"),
        ((), (), "empty"),
        ((0,), ((0, 1),), ">= 1"),
        ((-2,), ((0, 1),), ">= 1"),
        ((2.5,), ((0, 1),), "int"),
        ((True,), ((0, 1),), "int"),
        ((3,), ((1, 1),), "low < high"),
        ((3,), ((2, 1),), "low < high"),
        ((3,), ((0, float("inf")),), "finite"),
        ((3,), ((0, float("nan")),), "finite"),
        ((3,), ((0, 1, 2),), "pair"),
        ((3,), (5,), "pair"),
        ("ab", ((0, 1), (0, 1)), "sequence"),
    ],
)
def test_constructor_validation(dims, ranges, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GridArchive(dims, ranges)


def test_bad_qd_offset() -> None:
    with pytest.raises(ValueError, match="qd_offset"):
        GridArchive((2,), ((0, 1),), qd_offset=float("nan"))


def test_geometry() -> None:
    g = GridArchive([2, 3, 4], [(0, 1), (-3, 3), (10, 20)], qd_offset=1.5)
    assert g.dims == (2, 3, 4) and g.num_cells == 24
    assert g.ranges == ((0.0, 1.0), (-3.0, 3.0), (10.0, 20.0))
    assert g.params == {
        "dims": [2, 3, 4],
        "ranges": [[0.0, 1.0], [-3.0, 3.0], [10.0, 20.0]],
        "qd_offset": 1.5,
    }
    assert g.grid_index([0.0, -3.0, 10.0]) == (0, 0, 0)
    assert g.grid_index([1.0, 3.0, 20.0]) == (1, 2, 3)  # exactly at high -> last cell
    assert g.grid_index([0.49, -1.01, 12.49]) == (0, 0, 0)
    assert g.grid_index([0.5, -1.0, 12.5]) == (1, 1, 1)  # a lower bin edge belongs to the upper bin
    assert g.grid_index([-5.0, 99.0, 15.0]) == (0, 2, 2)  # clipped into the edge cells
    assert g.index_of([1.0, 3.0, 20.0]) == 23
    rng = np.random.default_rng(0)
    for _ in range(200):  # row-major, like numpy
        d = rng.uniform([-1, -4, 5], [2, 4, 25])
        assert g.index_of(d) == np.ravel_multi_index(g.grid_index(d), (2, 3, 4))


def test_far_out_of_range_descriptors_clip_to_the_edge() -> None:
    # pyribs casts the scaled value to int32 before clipping, so values like 1e12 wrap around
    # into cell 0 there; clipping the descriptor first keeps them in the edge cell.
    g = GridArchive([10], [(0, 1)])
    assert g.index_of([1e12]) == 9 and g.index_of([5e8]) == 9 and g.index_of([1e300]) == 9
    assert g.index_of([-1e12]) == 0 and g.index_of([-1e300]) == 0


def test_index_of_validates() -> None:
    g = GridArchive([2, 2], [(0, 1), (0, 1)])
    for bad in ([0.5], [0.5, 0.5, 0.5], [np.nan, 0.5], "ab", [[0.5, 0.5]]):
        with pytest.raises(ValueError):
            g.index_of(bad)


def test_descriptor_required() -> None:
    g = GridArchive([2], [(0, 1)])
    with pytest.raises(ValueError, match="needs a descriptor"):
        g.add("a", 1.0)
    assert len(g) == 0 and g.stats().num_adds == 0


def test_insertion_rule_strictly_greater_and_ties_keep_incumbent() -> None:
    g = GridArchive([2], [(0, 1)])
    assert g.add("first", 1.0, [0.1], elite_id="a")
    assert not g.add("tie", 1.0, [0.2], elite_id="b")  # same cell, equal fitness: incumbent stays
    assert not g.add("worse", 0.5, [0.3], elite_id="c")
    assert g.get("a").agent == "first" and "b" not in g and "c" not in g
    assert g.add("better", 1.0 + 1e-12, [0.4], elite_id="d")
    assert "a" not in g and g.elite_in_cell(0).id == "d"
    assert g.elite_in_cell(1) is None
    assert g.add("other cell", -5.0, [0.9], elite_id="e")  # an empty cell takes anything
    assert [e.id for e in g] == ["d", "e"]
    s = g.stats()
    assert (s.num_adds, s.num_inserted, s.num_elites, s.coverage) == (5, 3, 2, 1.0)
    with pytest.raises(KeyError):
        g.get("a")


def test_descriptor_stored_unclipped() -> None:
    g = GridArchive([2], [(0, 1)])
    g.add("a", 1.0, [7.5])
    assert g.elites()[0].descriptor == (7.5,) and g.elites()[0].cell == 1
