"""k-means used by the clustering-based selection."""

from __future__ import annotations

import numpy as np
import pytest

from pdo.archive_service.clustering import kmeans, kmeans_plus_plus


def blobs(seed: int, k: int = 4, per: int = 50, dim: int = 3, spread: float = 0.05):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-10, 10, size=(k, dim))
    while min(np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1 :]) < 3:
        centres = rng.uniform(-10, 10, size=(k, dim))
    truth = np.repeat(np.arange(k), per)
    points = centres[truth] + rng.normal(0, spread, size=(k * per, dim))
    order = rng.permutation(len(points))
    return points[order], truth[order], centres


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """True when the labelings group the points identically (up to renaming clusters)."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@pytest.mark.parametrize("seed", range(6))
def test_recovers_well_separated_blobs(seed: int) -> None:
    points, truth, centres = blobs(seed)
    result = kmeans(points, 4, np.random.default_rng(seed))
    assert same_partition(result.labels, truth)
    # Each found centre sits on a true centre.
    dist = np.linalg.norm(result.centers[:, None, :] - centres[None, :, :], axis=2)
    assert np.all(dist.min(axis=1) < 0.05)
    assert result.labels.shape == (len(points),) and result.centers.shape == (4, 3)
    assert result.inertia == pytest.approx(((points - result.centers[result.labels]) ** 2).sum())


def test_deterministic_given_seed() -> None:
    points = np.random.default_rng(5).normal(size=(300, 2))  # no real structure: init matters
    a = kmeans(points, 7, np.random.default_rng(42))
    b = kmeans(points, 7, np.random.default_rng(42))
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.centers, b.centers)
    assert a.inertia == b.inertia and a.n_iter == b.n_iter


def test_matches_scipy_on_blobs() -> None:
    vq = pytest.importorskip("scipy.cluster.vq")
    points, truth, _ = blobs(9, k=5, dim=2)
    ours = kmeans(points, 5, np.random.default_rng(0))
    _, scipy_labels = vq.kmeans2(points, 5, minit="++", seed=np.random.default_rng(0))
    assert same_partition(ours.labels, truth)
    if len(set(scipy_labels.tolist())) == 5:
        scipy_inertia = sum(
            ((points[scipy_labels == j] - points[scipy_labels == j].mean(0)) ** 2).sum() for j in range(5)
        )
        assert ours.inertia <= scipy_inertia * (1 + 1e-9)


def test_edge_cases() -> None:
    rng = np.random.default_rng(0)
    points = rng.normal(size=(6, 2))
    one = kmeans(points, 1, rng)
    assert np.allclose(one.centers[0], points.mean(axis=0)) and set(one.labels.tolist()) == {0}
    each = kmeans(points, 6, rng)  # k == N: every point its own cluster
    assert sorted(each.labels.tolist()) == list(range(6)) and each.inertia == pytest.approx(0.0, abs=1e-12)
    same = kmeans(np.ones((5, 3)), 3, rng)  # fewer distinct points than k: no crash
    assert same.inertia == pytest.approx(0.0) and set(same.labels.tolist()) <= {0, 1, 2}


def test_kmeans_plus_plus_picks_distinct_points() -> None:
    points = np.arange(10.0)[:, None] * np.array([[1.0, 2.0]])
    for seed in range(5):
        centres = kmeans_plus_plus(points, 10, np.random.default_rng(seed))
        assert len({tuple(c) for c in centres}) == 10  # D^2 weighting never redraws a centre


@pytest.mark.parametrize(
    ("points", "k", "error"),
    [
        (np.zeros((4, 2)), 0, ValueError),
        (np.zeros((4, 2)), 5, ValueError),
        (np.zeros((4, 2)), 2.0, ValueError),
        (np.zeros(4), 1, ValueError),
        (np.zeros((0, 2)), 1, ValueError),
        (np.array([[0.0, np.nan]]), 1, ValueError),
    ],
)
def test_invalid_input(points, k, error) -> None:
    with pytest.raises(error):
        kmeans(points, k, np.random.default_rng(0))


def test_rng_must_be_a_generator() -> None:
    with pytest.raises(TypeError, match="Generator"):
        kmeans(np.zeros((3, 1)), 1, 0)
