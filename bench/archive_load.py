"""The archive under load while it snapshots: 32 simulated learners submitting for 60 s, a client
asking for the stats every 50 ms, nothing lost or duplicated.

    python bench/archive_load.py [--learners 32 --seconds 60 --snapshot-s 2]

The archive runs as its own process (``python -m pdo.archive_service.worker``), a priority archive
large enough that nothing is evicted, so every acknowledged insertion must be in the final
archive, once. Submissions are agents of the run's layout (``AgentSchema.example``, the smoke
Pendulum config's). Snapshots every ``--snapshot-s`` seconds, so they happen throughout and grow
with the archive. Reports the stats query's latency (p50, p99, max) against the latency of the same
query to a bare Zenoh queryable in this process, measured in the same run; the acknowledged,
stored, lost and duplicated counts; and the archive's peak RSS (VmHWM).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pdo.agent.schema import AgentSchema
from pdo.archive_service.book import ArchiveBook
from pdo.config.loader import load_config, save_config
from pdo.wire import protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, EliteInfo, SubmitReply
from pdo.wire.transport import TransportError, open_client, open_router, request, request_json

ROOT = Path(__file__).resolve().parents[1]


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learners", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--snapshot-s", type=float, default=2.0)
    parser.add_argument("--port", type=int, default=17733)
    args = parser.parse_args()
    config = load_config(ROOT / "configs" / "smoke" / "pdo-pendulum.yaml", [
        "run_id=bench-load", "archive={kind: priority, capacity: 1000000}",
        f"zenoh.listen=[tcp/127.0.0.1:{args.port}]", "zenoh.coordinator_timeout_s=null",
        f"logging.snapshot_interval_s={args.snapshot_s}"])
    keys = RunKeys(config.run_id)
    state = protocol.tensor_dict(AgentSchema.for_run(config).example())
    router = open_router(config.zenoh)
    bare = router.declare_queryable("bench/bare-stats", lambda query: query.reply(query.key_expr, b"{}"))
    acknowledged: list[list[str]] = [[] for _ in range(args.learners)]
    refused = [0]
    with tempfile.TemporaryDirectory() as tmp:
        config_path = save_config(config, Path(tmp) / "config.yaml")
        archive = subprocess.Popen([sys.executable, "-m", "pdo.archive_service.worker", "--config", str(config_path),
                                    "--run-dir", tmp], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            probe = open_client(config.zenoh)
            for _ in range(300):
                try:
                    request_json(probe, keys.archive_stats, timeout=1.0)
                    break
                except TransportError:
                    time.sleep(0.2)
            deadline = time.monotonic() + args.seconds

            def learner(index: int) -> None:
                session = open_client(config.zenoh)
                while time.monotonic() < deadline:
                    name = f"l{index}-{uuid.uuid4().hex[:12]}"
                    submission = AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=0.0, learner=index),
                                                 state=state)
                    try:
                        own = keys.archive_submit_from("learner", index)  # the key names the sender
                        if request(session, own, submission, SubmitReply, timeout=30.0).inserted:
                            acknowledged[index].append(name)
                    except TransportError:
                        refused[0] += 1
                session.close()

            latencies: dict[str, list[float]] = {"archive": [], "bare": []}

            def watcher() -> None:
                while time.monotonic() < deadline:
                    for side, key in (("archive", keys.archive_stats), ("bare", "bench/bare-stats")):
                        started = time.perf_counter()
                        list(probe.get(key, timeout=10.0))
                        latencies[side].append(time.perf_counter() - started)
                    time.sleep(0.05)

            threads = [threading.Thread(target=learner, args=(i,)) for i in range(args.learners)]
            threads.append(threading.Thread(target=watcher))
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            peak = _peak_rss_mb(archive.pid)
            probe.close()
        finally:
            archive.terminate()
            archive.wait(timeout=120)
            bare.undeclare()
            router.close()
        final = ArchiveBook.read(config.archive, Path(tmp) / "archive")
        stored = [e.id for e in final]
    sent = [name for names in acknowledged for name in names]
    lost = set(sent) - set(stored)
    duplicated = len(stored) - len(set(stored))
    table = Table(title=f"{args.learners} learners for {args.seconds:g} s, snapshots every {args.snapshot_s:g} s")
    for column in ("measure", "value"):
        table.add_column(column, justify="right")
    for side in ("archive", "bare"):
        values = latencies[side]
        table.add_row(f"{side} stats query p50 / p99 / max (ms)", f"{1000 * statistics.median(values):.1f} / "
                      f"{1000 * _percentile(values, 0.99):.1f} / {1000 * max(values):.1f} ({len(values)} queries)")
    ratio = _percentile(latencies["archive"], 0.99) / _percentile(latencies["bare"], 0.99)
    table.add_row("p99 ratio archive / bare", f"{ratio:.1f}")
    table.add_row("acknowledged insertions", str(len(sent)))
    table.add_row("stored in the final archive", str(len(stored)))
    table.add_row("acknowledged but lost", str(len(lost)))
    table.add_row("duplicated", str(duplicated))
    table.add_row("submissions not answered (timeouts)", str(refused[0]))
    table.add_row("archive peak RSS (MiB)", f"{peak:.0f}")
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
