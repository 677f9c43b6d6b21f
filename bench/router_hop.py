"""What an extra router costs per submission: 1 MB queries to a bare receiver behind the run's
router, sent from clients of that router (the baseline), of a second router peered with it, and of
a third peered with the second (``pdo router``), in the same run.

    python bench/router_hop.py [--payload-mb 1 --requests 200 --senders 8 --seconds 4]

The receiver (a client of the first router, in its own process) takes delivery of each payload and
answers a few bytes, as ``bench/archive_throughput.py``'s bare side does. Latency: one sender, one
request at a time, median and 90th percentile. Throughput: ``--senders`` threads, each its own
client session. The first router is a session of this process, as the coordinator's is; the other
two are ``pdo router`` processes. On one machine the hops are loopback TCP: what this measures is
the routers' own work (a copy and a re-send of every message), not a network's latency.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np
from archive_throughput import BARE_SERVER, senders
from rich.console import Console
from rich.table import Table

from pdo.config import ZenohConfig
from pdo.wire.transport import free_tcp_ports, open_client, open_router

KEY = "bench/hop"


def _ask(session, payload: bytes) -> None:
    for reply in session.get(KEY, payload=payload, timeout=30.0):
        if reply.ok is not None:
            return
    raise RuntimeError("no reply")


def _wait_for_receiver(endpoint: str, payload: bytes) -> None:
    """Until the router at ``endpoint`` is up and the receiver answers through it."""
    deadline = time.monotonic() + 30
    while True:
        try:
            session = open_client(ZenohConfig(), [endpoint])
            break
        except Exception:  # the pdo router process is still starting
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    while True:
        try:
            _ask(session, payload[:16])
            break
        except RuntimeError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    session.close()


def latency_ms(endpoint: str, payload: bytes, requests: int) -> tuple[float, float]:
    session = open_client(ZenohConfig(), [endpoint])
    for _ in range(10):  # warm-up
        _ask(session, payload)
    times = []
    for _ in range(requests):
        start = time.perf_counter()
        _ask(session, payload)
        times.append(1e3 * (time.perf_counter() - start))
    session.close()
    return statistics.median(times), float(np.percentile(times, 90))


def throughput(endpoint: str, payload: bytes, count: int, seconds: float) -> float:
    return senders(lambda: open_client(ZenohConfig(), [endpoint]), count, seconds,
                   lambda session, _: _ask(session, payload))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--payload-mb", type=float, default=1.0)
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--senders", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    payload = np.random.default_rng(0).bytes(int(args.payload_mb * 2**20))
    first, second, third = free_tcp_ports(3)
    endpoints = [f"tcp/127.0.0.1:{p}" for p in (first, second, third)]
    router = open_router(ZenohConfig(listen=[endpoints[0]]))
    cli = [sys.executable, "-m", "pdo.cli", "router"]
    others = [subprocess.Popen([*cli, "--listen", endpoints[1], "--connect", endpoints[0]]),
              subprocess.Popen([*cli, "--listen", endpoints[2], "--connect", endpoints[1]])]
    receiver = subprocess.Popen([sys.executable, "-c", BARE_SERVER, endpoints[0], KEY])
    try:
        for endpoint in endpoints:
            _wait_for_receiver(endpoint, payload)
        rows = []
        for hops, endpoint in enumerate(endpoints):
            median, p90 = latency_ms(endpoint, payload, args.requests)
            rows.append((hops, median, p90, throughput(endpoint, payload, args.senders, args.seconds)))
    finally:
        for process in (receiver, *others):
            process.terminate()
            process.wait(timeout=20)
        router.close()
    base = rows[0]
    table = Table(title=f"{args.payload_mb:g} MB queries through 1, 2 and 3 routers, one machine (loopback)")
    for column in ("routers on the way", "latency ms (median, p90)", "ratio", "extra ms per router",
                   f"throughput/s, {args.senders} senders", "ratio"):
        table.add_column(column, justify="right")
    for hops, median, p90, rate in rows:
        extra = f"{(median - base[1]) / hops:.2f}" if hops else ""
        table.add_row(f"{hops + 1}" + (" (baseline)" if hops == 0 else ""), f"{median:.2f}, {p90:.2f}",
                      f"{median / base[1]:.2f}", extra, f"{rate:.0f}", f"{rate / base[3]:.2f}")
    Console().print(table)


if __name__ == "__main__":
    main()
