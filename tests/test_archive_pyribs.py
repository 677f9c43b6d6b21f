"""GridArchive against pyribs' GridArchive (the reference MAP-Elites implementation).

pyribs is fed one solution at a time (``add_single``) so its batch rule (best of a batch per
cell) never applies; its solution is the insertion number, which tells us who holds each cell.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.archive_service import GridArchive

ribs_archives = pytest.importorskip("ribs.archives")
RibsGrid = ribs_archives.GridArchive

CONFIGS = [
    ((10,), ((0.0, 1.0),), 0.0),
    ((4, 5), ((-1.0, 1.0), (0.0, 3.0)), -5.0),
    ((3, 2, 4), ((0.0, 1.0), (-2.0, 2.0), (10.0, 11.0)), 2.5),
    ((7, 3), ((0.0, 0.7), (-0.3, 0.3)), 0.0),  # bin widths that are not exact in binary
]


def make_pair(dims, ranges, offset):
    ours = GridArchive(dims, ranges, qd_offset=offset)
    ribs = RibsGrid(solution_dim=1, dims=list(dims), ranges=list(ranges), qd_score_offset=offset)
    return ours, ribs


def assert_same(ours: GridArchive, ribs) -> None:
    s, r = ours.stats(), ribs.stats
    assert s.num_elites == r.num_elites
    assert s.coverage == pytest.approx(float(r.coverage), rel=1e-12)
    assert s.qd_score == pytest.approx(float(r.qd_score), rel=1e-9, abs=1e-6)
    raw = float(r.qd_score) + ours.qd_offset * r.num_elites  # pyribs reports only the offset score
    assert s.qd_score_raw == pytest.approx(raw, rel=1e-9, abs=1e-6)
    if r.obj_max is None:
        assert s.max_fitness is None
    else:
        assert s.max_fitness == float(r.obj_max)
        assert s.mean_fitness == pytest.approx(float(r.obj_mean), rel=1e-9, abs=1e-6)
    data = ribs.data()
    held = {
        int(i): (int(sol[0]), float(obj))
        for i, sol, obj in zip(data["index"], data["solution"], data["objective"], strict=True)
    }
    assert {e.cell: (e.agent, e.fitness) for e in ours} == held


def edge_values(dims, ranges) -> np.ndarray:
    """Per-dimension bin edges, their float neighbours, the range ends and points beyond them."""
    cols = []
    for n, (low, high) in zip(dims, ranges, strict=True):
        edges = np.linspace(low, high, n + 1)
        near = np.concatenate([edges, np.nextafter(edges, -np.inf), np.nextafter(edges, np.inf)])
        span = high - low
        cols.append(np.concatenate([near, edges - 1e-7, edges + 1e-7, [low - 3 * span, high + 3 * span]]))
    size = max(len(c) for c in cols)
    return np.stack([np.resize(c, size) for c in cols], axis=1)


@pytest.mark.parametrize(("dims", "ranges", "offset"), CONFIGS)
def test_index_of_matches_pyribs(dims, ranges, offset) -> None:
    ours, ribs = make_pair(dims, ranges, offset)
    rng = np.random.default_rng(1)
    low, high = np.array(ranges).T
    span = high - low
    edges = edge_values(dims, ranges)
    # Uniform draws beyond the ranges, the edge rows, and edge values mixed across dimensions
    # (each column shuffled on its own).
    uniform = rng.uniform(low - span, high + span, size=(2000, len(dims)))
    measures = np.concatenate([uniform, edges, rng.permuted(edges, axis=0)])
    expected = ribs.index_of(measures)
    assert [ours.index_of(m) for m in measures] == expected.tolist()


@pytest.mark.parametrize(("dims", "ranges", "offset"), CONFIGS)
@pytest.mark.parametrize("seed", [0, 1])
def test_random_streams_match_pyribs(dims, ranges, offset, seed) -> None:
    ours, ribs = make_pair(dims, ranges, offset)
    rng = np.random.default_rng(seed)
    low, high = np.array(ranges).T
    span = high - low
    edges = edge_values(dims, ranges)
    for i in range(400):
        # exact bin edges and their neighbours, or anything including descriptors outside the ranges
        m = edges[rng.integers(len(edges))] if i % 5 == 0 else rng.uniform(low - 0.5 * span, high + 0.5 * span)
        # Rounded fitness makes ties frequent, exercising the strictly-greater rule.
        f = float(np.round(rng.normal(0, 3), 0 if i % 2 else 6))
        status = int(ribs.add_single([i], f, m)["status"])
        assert ours.add(i, f, m) == (status > 0)
        if i % 50 == 0:
            assert_same(ours, ribs)
    assert_same(ours, ribs)


measure = st.one_of(
    st.floats(-3.0, 4.0, allow_nan=False),
    st.sampled_from([-1.0, 0.0, 0.2, 0.25, 0.5, 0.6, 0.75, 1.0, 3.0, np.nextafter(0.5, 0.0), 1.0 + 1e-9]),
)


@settings(max_examples=60, deadline=None)
@given(
    stream=st.lists(
        st.tuples(st.one_of(st.floats(-1e6, 1e6), st.integers(-3, 3).map(float)), measure, measure),
        min_size=1,
        max_size=60,
    ),
    offset=st.sampled_from([0.0, -100.0, 3.5]),
)
def test_hypothesis_streams_match_pyribs(stream, offset) -> None:
    ours, ribs = make_pair((4, 5), ((0.0, 1.0), (0.0, 1.0)), offset)
    for i, (f, x, y) in enumerate(stream):
        status = int(ribs.add_single([i], f, [x, y])["status"])
        assert ours.add(i, f, [x, y]) == (status > 0)
    assert_same(ours, ribs)
