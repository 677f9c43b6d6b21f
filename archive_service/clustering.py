"""k-means (Lloyd's algorithm with k-means++ seeding) in pure numpy.

Used by :meth:`Archive.select_clustered` (the clustering-based selection of EDO-CS): cluster the
elites' descriptors and keep the best elite of each cluster. All randomness comes from an
explicit ``np.random.Generator`` so a seed fixes the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class KMeansResult:
    """Outcome of :func:`kmeans`.

    Attributes:
        labels: ``(N,)`` int array, cluster of each point in ``[0, k)``.
        centers: ``(k, D)`` float64 array of cluster centres.
        inertia: sum of squared distances of points to their centre.
        n_iter: Lloyd iterations of the kept run.
    """

    labels: np.ndarray
    centers: np.ndarray
    inertia: float
    n_iter: int


def _sq_distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """``(N, k)`` squared Euclidean distances; the expanded form keeps memory at N*k."""
    d2 = (
        np.einsum("nd,nd->n", points, points)[:, None]
        - 2.0 * points @ centers.T
        + np.einsum("kd,kd->k", centers, centers)[None, :]
    )
    return np.maximum(d2, 0.0)  # cancellation can make exact matches slightly negative


def kmeans_plus_plus(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: ``(k, D)`` initial centres drawn from ``points`` ``(N, D)``.

    Each next centre is a point drawn with probability proportional to its squared distance to
    the nearest centre chosen so far; when every remaining point coincides with a centre
    (duplicate points), it falls back to a uniform draw.
    """
    n = points.shape[0]
    chosen = [int(rng.integers(n))]
    closest = _sq_distances(points, points[chosen])[:, 0]
    for _ in range(1, k):
        total = closest.sum()
        idx = int(rng.choice(n, p=closest / total)) if total > 0 else int(rng.integers(n))
        chosen.append(idx)
        closest = np.minimum(closest, _sq_distances(points, points[idx : idx + 1])[:, 0])
    return points[chosen].copy()


def _lloyd(
    points: np.ndarray, centers: np.ndarray, max_iter: int, tol: float
) -> tuple[np.ndarray, np.ndarray, float, int]:
    k = centers.shape[0]
    labels = np.full(points.shape[0], -1, dtype=np.int64)
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        d2 = _sq_distances(points, centers)
        new_labels = d2.argmin(axis=1)
        counts = np.bincount(new_labels, minlength=k)
        sums = np.zeros_like(centers)
        np.add.at(sums, new_labels, points)
        new_centers = centers.copy()
        filled = counts > 0
        new_centers[filled] = sums[filled] / counts[filled, None]
        # An emptied cluster takes the point farthest from its current centre, which splits
        # the worst-fitted cluster instead of leaving a dead centre (deterministic: argmax).
        nearest = d2[np.arange(points.shape[0]), new_labels]
        for j in np.flatnonzero(~filled):
            far = int(nearest.argmax())
            new_centers[j] = points[far]
            nearest[far] = -1.0
        shift = float(np.max(np.sum((new_centers - centers) ** 2, axis=1)))
        converged = np.array_equal(new_labels, labels) or shift <= tol
        centers, labels = new_centers, new_labels
        if converged:
            break
    d2 = _sq_distances(points, centers)
    labels = d2.argmin(axis=1)
    inertia = float(d2[np.arange(points.shape[0]), labels].sum())
    return labels, centers, inertia, n_iter


def kmeans(
    points: np.ndarray,
    k: int,
    rng: np.random.Generator,
    *,
    n_init: int = 4,
    max_iter: int = 100,
    tol: float = 1e-10,
) -> KMeansResult:
    """Cluster ``points`` ``(N, D)`` into ``k`` clusters, ``1 <= k <= N``.

    Runs ``n_init`` k-means++-seeded Lloyd runs and keeps the lowest inertia (ties: the first).
    A run stops when assignments stop changing, when no centre moves by more than ``tol``
    (squared), or after ``max_iter`` iterations. Clusters may end up empty only when there are
    fewer than ``k`` distinct points.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] == 0:
        raise ValueError(f"points must have shape (N, D) with N >= 1, got {points.shape}")
    if not np.isfinite(points).all():
        raise ValueError("points must be finite")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= points.shape[0]:
        raise ValueError(f"k must be an int in [1, {points.shape[0]}], got {k!r}")
    if n_init < 1 or max_iter < 1:
        raise ValueError("n_init and max_iter must be >= 1")
    best: tuple[np.ndarray, np.ndarray, float, int] | None = None
    for _ in range(n_init):
        run = _lloyd(points, kmeans_plus_plus(points, int(k), rng), max_iter, tol)
        if best is None or run[2] < best[2]:
            best = run
    assert best is not None
    labels, centers, inertia, n_iter = best
    return KMeansResult(labels=labels, centers=centers, inertia=inertia, n_iter=n_iter)
