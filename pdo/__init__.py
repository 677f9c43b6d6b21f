"""PDO core: typed config, wire protocol and codec, Zenoh key space, diversity math, policy nets.

Role packages live beside it under the same namespace: ``pdo.learner``, ``pdo.diversifier``,
``pdo.archive_service``, ``pdo.coordinator`` and ``pdo.envs``.
"""

__version__ = "0.1.0"
