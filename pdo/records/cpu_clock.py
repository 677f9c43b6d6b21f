"""Where a learner's CPU goes, by part, for the whole-run efficiency bench (issue 30).

Thread CPU seconds (``time.thread_time``), so that time spent waiting (for the CPU, for a
lockstep partner, for the network) is not charged and the transport's own threads are not mixed
in: ``bench/run_efficiency.py`` compares the sum with each process's CPU from ``/proc``. Two
clock reads a part, a few microseconds an env step of 16 envs.
"""

from __future__ import annotations

import resource
import time

#: the parts, in progress.csv's order: env steps, policy and value forwards while acting, the whole
#: rollout (both of those and the rest: normalisation, GAE, tensors), the update, the evaluations
PARTS = ("env", "policy", "rollout", "update", "eval")


class CpuClock:
    """Cumulative thread CPU seconds per part, charged by ``charge(part, since)``."""

    __slots__ = ("seconds",)

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)

    @staticmethod
    def now() -> float:
        return time.thread_time()

    def charge(self, part: str, since: float) -> float:
        """Add the thread CPU since ``since`` to ``part``; returns now, for the next part."""
        now = time.thread_time()
        self.seconds[part] += now - since
        return now

    def columns(self) -> dict[str, str]:
        """progress.csv's ``cpu_<part>_s`` columns, and ``cpu_s``: the whole process (every thread)."""
        return {f"cpu_{part}_s": f"{value:.4f}" for part, value in self.seconds.items()} | {
            "cpu_s": f"{time.process_time():.4f}"}


def process_tree_cpu_s() -> float:
    """CPU seconds (user + system) of this process and of every child it has waited for: at a run's
    end, its coordinator and the local workers it started and stopped (summary.json's ``cpu_s``)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
