"""The methods, one row each: what every method does differently from the others. Every part of
the system asks this table (``method_row(config.method).diversity_phase``), never compares
``config.method`` to a name, so a method's behaviour is read in one place. Pure.

| method | learners | diversity phase | joint term + bandit (lockstep) | exploitation | learner |
| --- | --- | --- | --- | --- | --- |
| ppo, ppg | one | - | - | - | itself |
| pbt | M | - | - | the worst takes an elite | ppo or ppg |
| pdo | M | yes (the diversifier) | - | the worst takes an elite | ppo or ppg |
| dvd, dse_ucb | M | - | yes | the worst takes an elite | ppo or ppg |
| edo_cs | M | - | yes | every learner takes a cluster best | ppo or ppg |
| ddes | M | - | - | the worst takes an elite | ddes |
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MethodRow:
    name: str
    population: bool  # M learners; False: one learner alone (population 1)
    diversity_phase: bool  # PDO's auxiliary phase, run by the diversifier
    lockstep: bool  # lambda * det(K) in every learner's loss, lambda from a bandit, the learners in lockstep
    exploit_all: bool  # every learner takes one of the cluster bests each exploitation round (EDO-CS)
    learner: str | None  # the learner algorithm it needs; None: ppo or ppg
    serial: bool  # runs in serial mode (the lockstep needs the processes' hub)
    #: what ``diversity.enabled`` must be, and why (None: either; the lockstep methods read diversity.* for
    #: their kernel whatever it says)
    diversity_enabled: tuple[bool, str] | None = None


def _row(name: str, population: bool = True, diversity_phase: bool = False, lockstep: bool = False,
         exploit_all: bool = False, learner: str | None = None,
         diversity_enabled: tuple[bool, str] | None = None) -> MethodRow:
    return MethodRow(name, population, diversity_phase, lockstep, exploit_all, learner, serial=not lockstep,
                     diversity_enabled=diversity_enabled)


METHODS: dict[str, MethodRow] = {row.name: row for row in (
    _row("ppo", population=False, learner="ppo"),
    _row("ppg", population=False, learner="ppg"),
    _row("pbt", diversity_enabled=(False, "pbt is pdo without the auxiliary phase")),
    _row("pdo", diversity_phase=True, diversity_enabled=(True, "without it, it is pbt")),
    _row("dvd", lockstep=True),
    _row("dse_ucb", lockstep=True),
    _row("edo_cs", lockstep=True, exploit_all=True),
    _row("ddes", learner="ddes", diversity_enabled=(False, "ddes has no diversity phase")),
)}


def method_row(name: str) -> MethodRow:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r} (one of {', '.join(METHODS)})") from None
