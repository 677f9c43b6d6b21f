"""PriorityArchive specifics: capacity, eviction order, optional descriptors."""

from __future__ import annotations

import numpy as np
import pytest

from pdo.archive_service import PriorityArchive


@pytest.mark.parametrize("capacity", [0, -1, 2.5, True, "3", None])
def test_bad_capacity(capacity) -> None:
    with pytest.raises(ValueError, match="capacity"):
        PriorityArchive(capacity)


def test_bad_descriptor_dim() -> None:
    with pytest.raises(ValueError, match="descriptor_dim"):
        PriorityArchive(3, descriptor_dim=0)


def test_full_queue_rejects_no_better_than_worst() -> None:
    p = PriorityArchive(3)
    assert all(p.add(f, f, elite_id=f"f{f}") for f in (1.0, 2.0, 3.0))
    assert not p.add("equal", 1.0)  # <= worst: rejected
    assert not p.add("lower", 0.0)
    assert p.add("better", 1.5, elite_id="b")
    assert [e.fitness for e in p] == [3.0, 2.0, 1.5] and "f1.0" not in p
    s = p.stats()
    assert (s.num_adds, s.num_inserted, s.num_elites, s.coverage) == (6, 4, 3, 1.0)
    assert s.min_fitness == 1.5 and s.max_fitness == 3.0


def test_equal_worst_evicts_oldest_first() -> None:
    p = PriorityArchive(3)
    for name in ("old", "mid", "new"):
        p.add(name, 1.0, elite_id=name)
    assert [e.id for e in p] == ["old", "mid", "new"]  # ties iterate oldest first
    p.add("x", 2.0, elite_id="x")
    assert [e.id for e in p] == ["x", "mid", "new"]
    p.add("y", 2.0, elite_id="y")
    assert [e.id for e in p] == ["x", "y", "new"]


def test_descriptors_optional_and_length_fixed_by_first() -> None:
    p = PriorityArchive(4)
    assert p.descriptor_dim is None
    p.add("no descriptor", 1.0)
    p.add("with", 2.0, [0.1, 0.2, 0.3])
    assert p.descriptor_dim == 3
    before = [e.id for e in p]
    with pytest.raises(ValueError, match="length 2"):
        p.add("wrong length", 5.0, [0.1, 0.2])
    assert [e.id for e in p] == before
    p.add("again", 3.0, np.zeros(3))
    p.add("none again", 0.5)
    assert [e.descriptor for e in p] == [(0.0, 0.0, 0.0), (0.1, 0.2, 0.3), None, None]
    p.clear()  # parameters, the fixed length included, survive clear()
    assert p.descriptor_dim == 3 and p.params["descriptor_dim"] == 3


def test_first_descriptor_fixes_length_even_when_rejected() -> None:
    p = PriorityArchive(1)
    p.add("a", 5.0)
    assert not p.add("b", 1.0, [0.0, 0.0])  # valid, just not good enough
    assert p.descriptor_dim == 2


def test_descriptor_dim_given_up_front() -> None:
    p = PriorityArchive(2, descriptor_dim=2)
    with pytest.raises(ValueError, match="length 3"):
        p.add("a", 1.0, [1.0, 2.0, 3.0])


def test_select_clustered_needs_descriptors() -> None:
    p = PriorityArchive(5)
    p.add("a", 1.0, [0.0, 0.0])
    p.add("b", 2.0, elite_id="no-desc")
    with pytest.raises(ValueError, match="no-desc"):
        p.select_clustered(1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="descriptor"):
        p.select_clustered(5, np.random.default_rng(0))  # also when k >= N


def test_coverage_is_fraction_of_capacity() -> None:
    p = PriorityArchive(8, qd_offset=1.0)
    for f in (1.0, 2.0):
        p.add("a", f)
    s = p.stats()
    assert (s.coverage, s.qd_score, s.mean_fitness, s.num_cells_or_capacity) == (0.25, 1.0, 1.5, 8)
    assert (s.qd_score_raw, s.qd_offset) == (3.0, 1.0)
