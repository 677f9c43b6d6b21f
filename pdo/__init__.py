"""PDO core: typed config, wire protocol and codec, Zenoh key space, diversity math, policy nets.

Role packages live beside it under the same namespace: ``pdo.learner``, ``pdo.diversifier``,
``pdo.archive_service``, ``pdo.coordinator`` and ``pdo.envs``. The Python API:

    import pdo
    summary = pdo.run("configs/smoke/pdo-pendulum.yaml", mode="serial")
    record = pdo.load_run(summary.run_dir)
"""

from pdo.api import MODES, RunRecord, load_run, run
from pdo.records.summary import Summary

__version__ = "0.1.0"
__all__ = ["MODES", "RunRecord", "Summary", "load_run", "run"]
