"""The contract both archive kinds share, run against each of them."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.archive_service import Archive, ArchiveStats, Elite, GridArchive, PriorityArchive
from pdo.archive_service.persistence import archive_to_document
from pdo.wire.codec import pack

QD_OFFSET = -10.0
FACTORIES = {
    "grid": lambda: GridArchive(dims=(4, 5), ranges=((0.0, 1.0), (-1.0, 1.0)), qd_offset=QD_OFFSET),
    "priority": lambda: PriorityArchive(capacity=12, qd_offset=QD_OFFSET),
}
SLOTS = {"grid": 20, "priority": 12}


@pytest.fixture(params=sorted(FACTORIES))
def kind(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def archive(kind: str) -> Archive:
    return FACTORIES[kind]()


def snapshot(archive: Archive) -> bytes:
    """The archive's full state (params, counters, every elite with its sequence number)."""
    return pack(archive_to_document(archive))


def brute_stats(archive: Archive, slots: int) -> dict:
    fits = [e.fitness for e in archive]
    n = len(fits)
    return {
        "num_elites": n,
        "coverage": n / slots,
        "qd_score": sum(f - archive.qd_offset for f in fits),
        "qd_score_raw": sum(fits),
        "qd_offset": archive.qd_offset,
        "qd_score_min": sum(f - min(fits) for f in fits) if fits else 0.0,
        "max_fitness": max(fits) if fits else None,
        "min_fitness": min(fits) if fits else None,
        "mean_fitness": sum(fits) / n if fits else None,
        "num_cells_or_capacity": slots,
    }


def assert_stats_consistent(archive: Archive, slots: int, num_adds: int, num_inserted: int) -> None:
    stats = archive.stats()
    expected = brute_stats(archive, slots)
    got = stats.as_dict()
    for key in ("num_elites", "num_cells_or_capacity", "max_fitness", "min_fitness", "qd_offset"):
        assert got[key] == expected[key], key
    for key in ("coverage", "qd_score", "qd_score_raw", "qd_score_min", "mean_fitness"):
        assert got[key] == (
            None if expected[key] is None else pytest.approx(expected[key], rel=1e-12, abs=1e-9)
        )
    assert (stats.num_adds, stats.num_inserted) == (num_adds, num_inserted)
    assert stats.num_elites == len(archive) == len(archive.elites()) <= slots


def fill(archive: Archive, n: int, seed: int = 0) -> list[bool]:
    rng = np.random.default_rng(seed)
    return [
        archive.add(f"agent-{i}", float(rng.normal()), rng.uniform(-0.2, 1.2, size=2), step=i, learner=i % 3)
        for i in range(n)
    ]


# ---------------------------------------------------------------- basics


def test_empty_archive(archive: Archive, kind: str) -> None:
    stats = archive.stats()
    assert isinstance(stats, ArchiveStats)
    assert stats.as_dict() == {
        "num_elites": 0,
        "coverage": 0.0,
        "qd_score": 0.0,
        "qd_score_raw": 0.0,
        "qd_offset": QD_OFFSET,
        "qd_score_min": 0.0,
        "max_fitness": None,
        "min_fitness": None,
        "mean_fitness": None,
        "num_cells_or_capacity": SLOTS[kind],
        "num_adds": 0,
        "num_inserted": 0,
    }
    assert len(archive) == 0 and list(archive) == [] and archive.elites() == []
    assert archive.top(3) == []
    assert archive.select_clustered(2, np.random.default_rng(0)) == []
    with pytest.raises(ValueError, match="empty"):
        archive.sample(1, np.random.default_rng(0))


def test_add_then_query(archive: Archive, kind: str) -> None:
    agent = {"w": np.arange(3.0)}
    assert archive.add(
        agent, 1.5, [0.3, -0.2], elite_id="e1", origin="diversity", learner=2, step=7, time=12.5
    )
    elite = archive.get("e1")
    assert isinstance(elite, Elite)
    assert elite.agent is agent  # stored as given
    assert (elite.fitness, elite.descriptor, elite.id) == (1.5, (0.3, -0.2), "e1")
    assert (elite.origin, elite.learner, elite.step, elite.time) == ("diversity", 2, 7, 12.5)
    expected_cell = archive.index_of([0.3, -0.2]) if kind == "grid" else None
    assert elite.cell == expected_cell
    assert "e1" in archive and "e2" not in archive and 5 not in archive
    assert list(archive) == [elite] and archive.elites() == [elite]
    with pytest.raises(KeyError, match="e2"):
        archive.get("e2")


def test_defaults_for_id_time_and_metadata(archive: Archive) -> None:
    before = time.time()
    for i in range(5):
        archive.add(i, float(i), [0.5, -0.9 + 0.4 * i])  # one grid cell each
    after = time.time()
    ids = [e.id for e in archive]
    assert len(set(ids)) == 5 and all(len(i) == 32 and int(i, 16) >= 0 for i in ids)
    for e in archive:
        assert before <= e.time <= after
        assert (e.origin, e.learner, e.step) == ("reward", None, 0)
        assert isinstance(e.fitness, float) and all(isinstance(v, float) for v in e.descriptor)


def test_numpy_and_int_inputs_are_normalised(archive: Archive) -> None:
    assert archive.add(
        "a", np.float32(2.0), np.array([0.5, 0.5], dtype=np.float32), learner=np.int64(1), step=3
    )
    elite = archive.elites()[0]
    assert type(elite.fitness) is float and type(elite.learner) is int
    assert elite.descriptor == (0.5, 0.5) and all(type(v) is float for v in elite.descriptor)
    assert archive.add("b", 3, (1, 0))  # plain ints are fine too
    assert archive.get(archive.top(1)[0].id).fitness == 3.0


def test_insertion_return_value_and_iteration(archive: Archive, kind: str) -> None:
    results = fill(archive, 150)
    assert sum(results) == archive.stats().num_inserted
    assert_stats_consistent(archive, SLOTS[kind], 150, sum(results))
    elites = list(archive)
    if kind == "grid":
        cells = [e.cell for e in elites]
        assert cells == sorted(cells) and len(set(cells)) == len(cells)
        assert all(e.cell == archive.index_of(e.descriptor) for e in elites)
    else:
        fits = [e.fitness for e in elites]
        assert fits == sorted(fits, reverse=True)
        assert all(e.cell is None for e in elites)
    for e in elites:
        assert e.agent == f"agent-{e.step}" and e.learner == e.step % 3
        assert archive.get(e.id) is e


def test_duplicate_id_is_rejected(archive: Archive) -> None:
    archive.add("a", 1.0, [0.1, 0.1], elite_id="same")
    before = snapshot(archive)
    with pytest.raises(ValueError, match="already in the archive"):
        archive.add("b", 5.0, [0.9, 0.9], elite_id="same")
    assert snapshot(archive) == before


BAD_ADDS = {
    "nan fitness": dict(fitness=math.nan),
    "inf fitness": dict(fitness=math.inf),
    "-inf fitness": dict(fitness=-math.inf),
    "str fitness": dict(fitness="1.0"),
    "None fitness": dict(fitness=None),
    "bool fitness": dict(fitness=True),
    "array fitness": dict(fitness=[1.0]),
    "nan descriptor": dict(descriptor=[math.nan, 0.0]),
    "inf descriptor": dict(descriptor=[0.0, math.inf]),
    "long descriptor": dict(descriptor=[0.0, 0.0, 0.0]),
    "short descriptor": dict(descriptor=[0.0]),
    "2-D descriptor": dict(descriptor=[[0.0, 0.0]]),
    "scalar descriptor": dict(descriptor=0.5),
    "str descriptor": dict(descriptor="ab"),
    "str items descriptor": dict(descriptor=["a", "b"]),
    "empty descriptor": dict(descriptor=[]),
    "ragged descriptor": dict(descriptor=[[0.0], 1.0]),
    "bad origin": dict(origin="bogus"),
    "None origin": dict(origin=None),
    "negative learner": dict(learner=-1),
    "float learner": dict(learner=1.5),
    "negative step": dict(step=-1),
    "float step": dict(step=2.0),
    "nan time": dict(time=math.nan),
    "str time": dict(time="now"),
    "empty id": dict(elite_id=""),
    "int id": dict(elite_id=5),
}


@pytest.mark.parametrize("case", sorted(BAD_ADDS))
def test_bad_input_raises_and_leaves_archive_unchanged(archive: Archive, case: str) -> None:
    fill(archive, 30)  # also fixes the priority archive's descriptor length to 2
    before, stats_before, order_before = snapshot(archive), archive.stats(), [e.id for e in archive]
    kwargs = dict(agent="x", fitness=100.0, descriptor=[0.5, 0.5]) | BAD_ADDS[case]
    with pytest.raises(ValueError):
        archive.add(**kwargs)
    assert snapshot(archive) == before
    assert archive.stats() == stats_before and [e.id for e in archive] == order_before


def test_top(archive: Archive) -> None:
    fill(archive, 60)
    everyone = sorted(archive, key=lambda e: -e.fitness)
    assert [e.id for e in archive.top(3)] == [e.id for e in everyone[:3]]
    assert [e.id for e in archive.top(1000)] == [e.id for e in everyone]
    assert archive.top(0) == []
    with pytest.raises(ValueError):
        archive.top(-1)


def test_top_breaks_ties_by_insertion_order(archive: Archive) -> None:
    for i, x in enumerate([0.9, 0.1, 0.5, 0.3]):
        archive.add(i, 1.0, [x, 0.0], elite_id=f"tie{i}")
    archive.add("best", 2.0, [0.7, 0.9], elite_id="best")
    assert [e.id for e in archive.top(5)] == ["best", "tie0", "tie1", "tie2", "tie3"]


def test_sample(archive: Archive) -> None:
    fill(archive, 60)
    n = len(archive)
    draw = archive.sample(500, np.random.default_rng(3))
    assert len(draw) == 500 and all(e.id in archive for e in draw)
    assert [e.id for e in draw] == [e.id for e in archive.sample(500, np.random.default_rng(3))]
    # Uniform: every elite shows up, and no elite is wildly over-represented.
    counts = np.bincount([[e.id for e in archive].index(d.id) for d in draw], minlength=n)
    assert counts.min() > 0 and counts.max() < 4 * 500 / n
    distinct = archive.sample(n, np.random.default_rng(4), replace=False)
    assert sorted(e.id for e in distinct) == sorted(e.id for e in archive)
    assert archive.sample(0, np.random.default_rng(0)) == []
    with pytest.raises(ValueError, match="distinct"):
        archive.sample(n + 1, np.random.default_rng(0), replace=False)
    with pytest.raises(TypeError, match="Generator"):
        archive.sample(1, 42)


def blob_descriptors() -> list[list[tuple[float, float]]]:
    """Three tight, far apart groups around grid-cell corners, so each point has its own cell."""
    offsets = [(-0.01, -0.01), (0.01, -0.01), (-0.01, 0.01)]
    return [[(cx + dx, cy + dy) for dx, dy in offsets] for cx, cy in [(0.25, -0.6), (0.75, 0.6), (0.25, 0.6)]]


def test_select_clustered_picks_best_of_each_blob(archive: Archive) -> None:
    best_ids = []
    for b, blob in enumerate(blob_descriptors()):
        for j, desc in enumerate(blob):
            archive.add(f"{b}-{j}", float(10 * b + j), desc, elite_id=f"{b}-{j}")
        best_ids.append(f"{b}-{len(blob) - 1}")
    for seed in range(5):
        chosen = archive.select_clustered(3, np.random.default_rng(seed))
        assert [e.id for e in chosen] == best_ids[::-1]  # best first


def test_select_clustered_contract(archive: Archive) -> None:
    fill(archive, 80)
    n = len(archive)
    picked = archive.select_clustered(4, np.random.default_rng(11))
    assert len(picked) == 4 and len({e.id for e in picked}) == 4
    assert [e.fitness for e in picked] == sorted((e.fitness for e in picked), reverse=True)
    again = archive.select_clustered(4, np.random.default_rng(11))
    assert [e.id for e in again] == [e.id for e in picked]  # deterministic given the seed
    assert picked[0].id == archive.top(1)[0].id  # the overall best is the best of its cluster
    everyone = archive.select_clustered(n, np.random.default_rng(0))
    assert [e.id for e in everyone] == [e.id for e in archive.top(n)]
    assert [e.id for e in archive.select_clustered(n + 5, np.random.default_rng(0))] == [
        e.id for e in everyone
    ]
    with pytest.raises(ValueError):
        archive.select_clustered(0, np.random.default_rng(0))


def test_select_clustered_with_duplicate_descriptors_still_returns_k(archive: Archive) -> None:
    for i in range(6):
        archive.add(i, float(i), [0.1, 0.1] if i < 5 else [0.9, 0.9])  # grid keeps 2, priority 6
    k = len(archive) - 1
    picked = archive.select_clustered(k, np.random.default_rng(0))
    assert len(picked) == k and len({e.id for e in picked}) == k


def test_clear(archive: Archive) -> None:
    fill(archive, 40)
    some_id = archive.elites()[0].id
    archive.clear()
    assert len(archive) == 0 and archive.stats().num_adds == 0 and archive.stats().num_inserted == 0
    assert some_id not in archive
    assert snapshot(archive) == snapshot(type(archive)(**archive.params))
    assert archive.add("again", 1.0, [0.5, 0.5])


# ---------------------------------------------------------------- invariants over insertion streams

fitnesses = st.floats(-1e6, 1e6, allow_nan=False)
coords = st.one_of(st.floats(-2.0, 3.0), st.sampled_from([-1.0, 0.0, 0.25, 0.5, 1.0, 0.4, 0.6]))
streams = st.lists(
    st.tuples(st.one_of(fitnesses, st.sampled_from([0.0, 1.0, -1.0])), coords, coords), max_size=80
)


@pytest.mark.parametrize("kind", sorted(FACTORIES))
@settings(max_examples=60, deadline=None)
@given(stream=streams)
def test_stream_invariants(kind: str, stream: list[tuple[float, float, float]]) -> None:
    archive = FACTORIES[kind]()
    inserted_count = 0
    for i, (f, x, y) in enumerate(stream):
        inserted = archive.add(i, f, [x, y], elite_id=str(i))
        inserted_count += inserted
        assert inserted == (str(i) in archive)
        assert len(archive) <= SLOTS[kind]
    assert_stats_consistent(archive, SLOTS[kind], len(stream), inserted_count)


@settings(max_examples=80, deadline=None)
@given(stream=streams)
def test_grid_cell_fitness_never_decreases(stream: list[tuple[float, float, float]]) -> None:
    archive = FACTORIES["grid"]()
    model: dict[int, tuple[float, str]] = {}  # cell -> (fitness, id): first of the maxima wins
    for i, (f, x, y) in enumerate(stream):
        cell = archive.index_of([x, y])
        old = model.get(cell)
        inserted = archive.add(i, f, [x, y], elite_id=str(i))
        assert inserted == (old is None or f > old[0])
        if inserted:
            model[cell] = (f, str(i))
        for c, (fit, eid) in model.items():  # no cell ever loses fitness or its elite
            held = archive.elite_in_cell(c)
            assert held is not None and held.id == eid and held.fitness == fit
    assert len(archive) == len(model)


@settings(max_examples=80, deadline=None)
@given(
    capacity=st.integers(1, 8),
    values=st.lists(st.floats(-1e9, 1e9, allow_nan=False), unique=True, max_size=60),
)
def test_priority_holds_top_capacity_of_distinct_stream(capacity: int, values: list[float]) -> None:
    archive = PriorityArchive(capacity)
    for i, f in enumerate(values):
        archive.add(i, f)
        assert [e.fitness for e in archive] == sorted(values[: i + 1], reverse=True)[:capacity]


@settings(max_examples=80, deadline=None)
@given(capacity=st.integers(1, 6), values=st.lists(st.integers(0, 4), max_size=60))
def test_priority_with_ties_follows_the_documented_rule(capacity: int, values: list[int]) -> None:
    archive = PriorityArchive(capacity)
    model: list[tuple[float, int]] = []  # (fitness, insertion order)
    for i, f in enumerate(values):
        if len(model) < capacity:
            model.append((f, i))
            expected = True
        else:
            worst = min(model)  # lowest fitness, and the oldest among equals
            expected = f > worst[0]
            if expected:
                model.remove(worst)
                model.append((f, i))
        assert archive.add(i, f, elite_id=str(i)) == expected
        assert [e.id for e in archive] == [str(j) for _, j in sorted(model, key=lambda t: (-t[0], t[1]))]
