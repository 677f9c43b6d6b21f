"""Regenerate the committed archive fixtures: ``python tests/data/make_fixtures.py``.

``archive_v1_grid.pdoa`` pins schema version 1: tests/test_archive_persistence.py checks that
it keeps loading with the expected content. Once SCHEMA_VERSION moves past 1, do not rewrite it
(this script refuses); add a fixture for the new version instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pdo.archive_service import SCHEMA_VERSION, GridArchive

HERE = Path(__file__).resolve().parent


def build_v1_grid() -> GridArchive:
    """Small grid with numpy weight payloads and string payloads; every value fixed."""
    archive = GridArchive(dims=(3, 2), ranges=((0.0, 1.0), (-1.0, 1.0)), qd_offset=-1.0)
    weights = {
        "w": np.arange(6, dtype=np.float32).reshape(2, 3) / 4,
        "b": np.array([0.5, -0.5], dtype=np.float32),
        "steps": np.array([1, 2, 3], dtype=np.int64),
    }
    archive.add(
        {"arch": "mlp", "weights": weights},
        1.25,
        (0.1, -0.5),
        elite_id="e-weights",
        origin="reward",
        learner=0,
        step=100,
        time=1700000000.5,
    )
    archive.add(
        "policy-as-string",
        -0.75,
        (0.9, 0.5),
        elite_id="e-string",
        origin="diversity",
        learner=1,
        step=200,
        time=1700000001.0,
    )
    archive.add("loses the tie", 1.25, (0.2, -0.6), elite_id="e-tie", step=300, time=1700000002.0)
    archive.add(
        {"w": np.full((2, 2), 7.0, dtype=np.float64)},
        2.0,
        (0.5, 0.9),
        elite_id="e-replaced",
        learner=2,
        step=400,
        time=1700000003.0,
    )
    archive.add("replacer", 3.0, (0.45, 0.8), elite_id="e-replacer", learner=2, step=500, time=1700000004.0)
    return archive


def main() -> None:
    if SCHEMA_VERSION != 1:
        raise SystemExit(f"refusing to overwrite the v1 fixture with schema_version {SCHEMA_VERSION}")
    path = HERE / "archive_v1_grid.pdoa"
    build_v1_grid().save(path)
    print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
