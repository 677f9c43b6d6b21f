"""Role indices handed out to joining workers that have not come up yet (pure: no transport, no clock).

A join reserves an index until the worker's liveliness token appears. A join request is untrusted:
its body names a host, and without an ACL (or with one TLS certificate for every learner) nothing
proves who asked. So a reservation expires after ``hold_s`` (a real worker's token appears within
seconds of its join), a host holds at most ``per_host`` unconfirmed reservations, and the run at
most ``pending_max``: a flood of joins holds a few indices for seconds, not every index for minutes
(issue 29). A worker refused for now is told when to try again (``JoinReply.retry_after_s``).
"""

from __future__ import annotations

from dataclasses import dataclass

Actor = tuple[str, int]  # (role, index)


@dataclass(frozen=True)
class Reservation:
    host: str
    at: float  # the caller's monotonic clock


class JoinBook:
    def __init__(self, hold_s: float, per_host: int, pending_max: int) -> None:
        self.hold_s, self.per_host, self.pending_max = hold_s, per_host, pending_max
        self._held: dict[Actor, Reservation] = {}

    def _expire(self, now: float) -> None:
        self._held = {actor: r for actor, r in self._held.items() if now - r.at < self.hold_s}

    def reserved(self, now: float) -> set[Actor]:
        """Indices handed out to workers still starting up."""
        self._expire(now)
        return set(self._held)

    def refusal(self, host: str, now: float) -> tuple[str, float] | None:
        """Why a join from ``host`` must wait, and for how long (seconds); None when it may go on."""
        self._expire(now)
        mine = [r.at for r in self._held.values() if r.host == host]
        if len(mine) >= self.per_host:
            return (f"{len(mine)} joins from {host} are still starting up (at most {self.per_host} a host)",
                    self._wait(mine, now))
        if len(self._held) >= self.pending_max:
            return (f"{len(self._held)} joins are still starting up (at most {self.pending_max} a run)",
                    self._wait([r.at for r in self._held.values()], now))
        return None

    def _wait(self, times: list[float], now: float) -> float:
        return max(0.0, min(times) + self.hold_s - now)

    def reserve(self, actor: Actor, host: str, now: float) -> None:
        self._held[actor] = Reservation(host, now)

    def confirm(self, actor: Actor) -> None:
        """The worker's token appeared: the index is busy for as long as it stays alive."""
        self._held.pop(actor, None)
