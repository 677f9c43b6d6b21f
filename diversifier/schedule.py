"""Which round's diversity phase the diversifier owes, and how many it skipped (pure).

The coordinator counts the rounds that call for a phase (``phases_due``) and names the latest
(``last_phase_round``); it republishes that every second. The diversifier runs one phase at a
time: when it is free and the count has moved past the one it last answered, it owes a phase
for the latest such round, and the rounds in between, which came while it was busy, are
skipped (not queued: a phase works on the newest archive and states).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class OwedPhase:
    round: int  # the round this phase answers
    phases_due: int  # the coordinator's count at that round
    skipped: int  # rounds that called for a phase since the last one answered, this one excluded


@dataclass
class PhaseLedger:
    answered_due: int = 0  # the coordinator's phases_due at the last phase run

    def owed(self, phases_due: int, last_phase_round: int | None) -> OwedPhase | None:
        if last_phase_round is None or phases_due <= self.answered_due:
            return None
        return OwedPhase(last_phase_round, phases_due, phases_due - self.answered_due - 1)

    def ran(self, phase: OwedPhase) -> None:
        self.answered_due = max(self.answered_due, phase.phases_due)
