"""The record an archive keeps for each agent it holds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

Origin = Literal["reward", "diversity"]
#: the values ``Elite.origin`` may take: which PDO phase produced the agent.
ORIGINS: tuple[str, ...] = ("reward", "diversity")


# eq=False: payloads are often numpy arrays whose ``==`` is elementwise, so a generated __eq__
# would raise "truth value of an array is ambiguous"; elites are identified by ``id`` instead.
@dataclass(frozen=True, slots=True, eq=False)
class Elite:
    """One agent held by an archive, with the metadata it was inserted with.

    Attributes:
        agent: the payload (e.g. a dict of weight arrays); stored as given, never inspected.
            After a save/load round trip it comes back in codec form: tuples as lists and
            tensors as numpy arrays.
        fitness: finite objective value; larger is better.
        descriptor: behaviour descriptor, a tuple of ``D`` finite floats, or None (priority
            archive only).
        id: unique id within the archive.
        origin: ``"reward"`` or ``"diversity"``: the phase that produced the agent.
        learner: index of the learner that produced it, or None.
        step: training step (environment or update count, caller's choice) at insertion.
        time: wall-clock unix seconds at insertion.
        cell: flat grid cell index (grid archive), None for the priority archive.
    """

    agent: Any
    fitness: float
    descriptor: tuple[float, ...] | None
    id: str
    origin: Origin
    learner: int | None
    step: int
    time: float
    cell: int | None
