"""A select flood from one learner against another learner's submissions (issue 29, item 5).

    python bench/select_flood.py [--burst 100 --burst-k 64 --seconds 30 --rate 100 --k 256]

The reproduced defect: logged in as learner-0, 100 selects (top, k = 64, full states) in 0.14 s
held the next submission's acknowledgement for 12.8 s, and 2,953 selects with k = 256 over 30 s
blocked every submission for more than 9 minutes. Here the archive runs as its own process
(``python -m pdo.archive_service.worker``) behind a router with the run's ACL, holding ``--elites``
agents of the smoke Pendulum layout; learner-0 floods, logged in as itself, and learner-1 submits
one agent after another, each waiting for its acknowledgement. Three phases, in one run:

1. baseline: learner-1's submissions alone;
2. burst: ``--burst`` selects (top, ``--burst-k``, full states) sent at once, then the submissions;
3. sustained: selects (top, ``--k``, full states) at ``--rate`` a second for ``--seconds``, with the
   submissions throughout.

Prints the acknowledgement latency p50 / p99 / max of each phase (the baseline is the reference),
what the flood's queries got (elites, busy, over budget, no reply), and the archive's counters.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pdo.agent.schema import AgentSchema
from pdo.archive_service.book import ArchiveBook
from pdo.config.loader import load_config, save_config
from pdo.wire import access, protocol
from pdo.wire.bus import decode_any
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteInfo, ErrorReply, SelectRequest, SubmitReply
from pdo.wire.transport import TransportError, open_client, open_router, request, request_json

ROOT = Path(__file__).resolve().parents[1]
ASK_TIMEOUT_S = 30.0  # what the roles ask with


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


class Submitter:
    """Learner-1: one submission after another, each waiting for its acknowledgement."""

    def __init__(self, session, keys: RunKeys, state: dict) -> None:
        self.session, self.key, self.state, self.count = session, keys.archive_submit_from("learner", 1), state, 0

    def submit(self) -> float:
        self.count += 1
        name = f"s{self.count}"
        submission = AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=-1e6 + self.count,
                                                                     descriptor=[0.0], learner=1), state=self.state)
        started = time.monotonic()
        request(self.session, self.key, submission, SubmitReply, timeout=600.0)
        return time.monotonic() - started

    def during(self, busy: threading.Event, least: int) -> list[float]:
        """Submissions while ``busy`` is set (and at least ``least``)."""
        latencies = []
        while busy.is_set() or len(latencies) < least:
            latencies.append(self.submit())
        return latencies


def _outcome(receiver) -> str:
    try:
        for reply in receiver:
            if reply.ok is None:
                return "no reply"
            message = decode_any(reply.ok.payload.to_bytes())
            if isinstance(message, ErrorReply):
                return message.error.split(":", 1)[0]  # busy / over budget
            return "elites"
        return "no reply"
    except Exception as exc:  # the session closed under it
        return type(exc).__name__


class Flooder:
    """Learner-0: selects sent without waiting for their replies; what each got, counted afterwards."""

    def __init__(self, session, keys: RunKeys) -> None:
        self.session, self.key, self.receivers = session, keys.archive_select_from("learner", 0), []

    def send(self, k: int) -> None:
        payload = protocol.encode(SelectRequest(mode="top", k=k))
        self.receivers.append(self.session.get(self.key, payload=payload, timeout=ASK_TIMEOUT_S))

    def sustained(self, k: int, rate: float, seconds: float, busy: threading.Event) -> None:
        started = time.monotonic()
        while (elapsed := time.monotonic() - started) < seconds:
            self.send(k)
            time.sleep(max(0.0, (len(self.receivers) / rate) - elapsed) if rate > 0 else 0.0)
        busy.clear()

    def outcomes(self) -> Counter:
        counts = Counter(_outcome(receiver) for receiver in self.receivers)
        self.receivers = []
        return counts


def _row(table: Table, phase: str, latencies: list[float], flood: str) -> None:
    ms = [1000 * x for x in latencies]
    table.add_row(phase, str(len(ms)), f"{_percentile(ms, 0.5):.1f}", f"{_percentile(ms, 0.99):.1f}",
                  f"{max(ms, default=float('nan')):.1f}", flood)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elites", type=int, default=256, help="agents in the archive before the flood")
    parser.add_argument("--baseline", type=int, default=20, help="submissions in the baseline phase")
    parser.add_argument("--burst", type=int, default=100)
    parser.add_argument("--burst-k", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=30.0, help="the sustained flood's length (0: skip it)")
    parser.add_argument("--rate", type=float, default=100.0, help="sustained selects a second")
    parser.add_argument("--k", type=int, default=256)
    parser.add_argument("--port", type=int, default=17744)
    args = parser.parse_args()
    config = load_config(ROOT / "configs" / "smoke" / "pdo-pendulum.yaml", [
        "run_id=bench-flood", "archive={kind: priority, capacity: 1000000}",
        f"zenoh.listen=[tcp/127.0.0.1:{args.port}]", "zenoh.coordinator_timeout_s=null"])
    keys = RunKeys(config.run_id)
    state = protocol.tensor_dict(AgentSchema.for_run(config).example())
    console = Console()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp)
        book = ArchiveBook(config.archive, run_dir / "archive", schema=AgentSchema.for_run(config))
        book.submit_many([AgentSubmission(request_id=f"e{i}", info=EliteInfo(id=f"e{i}", fitness=float(i),
                                                                             descriptor=[0.0]), state=state)
                          for i in range(args.elites)])
        book.close()
        router = open_router(config.zenoh, access.prepare(config, run_dir))  # the run's ACL and logins
        config_path = save_config(config, run_dir / "config.yaml")
        archive = subprocess.Popen([sys.executable, "-m", "pdo.archive_service.worker", "--config", str(config_path),
                                    "--run-dir", tmp], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sessions = [open_client(config.zenoh, login=access.login(run_dir, role, i))
                    for role, i in (("learner", 0), ("learner", 1), ("viewer", 0))]
        try:
            for _ in range(300):
                try:
                    request_json(sessions[2], keys.archive_stats, timeout=1.0)
                    break
                except TransportError:
                    time.sleep(0.1)
            flooder, submitter = Flooder(sessions[0], keys), Submitter(sessions[1], keys, state)
            table = Table(title="learner-1's submission acknowledgements (ms) while learner-0 floods selects")
            for column in ("phase", "submissions", "p50", "p99", "max", "the flood's selects got"):
                table.add_column(column, justify="left" if column in ("phase", "the flood's selects got") else "right")
            _row(table, "baseline (no flood)", [submitter.submit() for _ in range(args.baseline)], "-")

            started = time.monotonic()
            for _ in range(args.burst):
                flooder.send(args.burst_k)
            sent_s = time.monotonic() - started
            time.sleep(0.2)  # the burst is at the archive, as in the issue
            first = submitter.submit()
            burst = [first, *(submitter.submit() for _ in range(args.baseline - 1))]
            outcomes = flooder.outcomes()
            _row(table, f"burst: {args.burst} x k={args.burst_k} in {sent_s:.3f} s (first ack {first:.3f} s)",
                 burst, ", ".join(f"{n} {what}" for what, n in outcomes.most_common()))

            if args.seconds > 0:
                busy = threading.Event()
                busy.set()
                thread = threading.Thread(target=flooder.sustained, args=(args.k, args.rate, args.seconds, busy))
                thread.start()
                sustained = submitter.during(busy, least=1)
                thread.join()
                sent = len(flooder.receivers)
                outcomes = flooder.outcomes()
                _row(table, f"sustained: {sent} x k={args.k} over {args.seconds:g} s", sustained,
                     ", ".join(f"{n} {what}" for what, n in outcomes.most_common()))
            console.print(table)
            stats = request_json(sessions[2], keys.archive_stats, timeout=5.0)
            console.print({name: stats.get(name) for name in ("num_queries_busy", "num_queries_over_budget",
                                                               "num_queries_expired", "num_submissions")})
        finally:
            for session in sessions:
                session.close()
            archive.terminate()
            archive.wait(60)
            router.close()


if __name__ == "__main__":
    main()
