"""Archive submissions per second for 1 MB policies from many simulated learners, against the same
payloads through bare Zenoh queries (a queryable that only answers) in the same run.

    python bench/archive_throughput.py [--learners 16 --seconds 10 --megabytes 1]

Both sides: a router session in this process, the receiver in a separate process (the bare one
takes delivery of each payload and answers "ok"), ``--learners`` sender threads each with its
own client session. The archive is a priority queue of 10 with
random fitnesses, so most submissions are rejected on merit and the accepted ones pay a journal
fsync. Target: archive >= 0.5 x bare.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo import protocol
from pdo.config import RunConfig
from pdo.config_loader import save_config
from pdo.keys import RunKeys
from pdo.protocol import AgentSubmission, ArchiveStatsReply, EliteInfo, SubmitReply
from pdo.transport import TransportError, open_client, open_router, request

BARE_SERVER = """
import sys, time, zenoh, json
c = zenoh.Config()
c.insert_json5("mode", '"client"'); c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
q = s.declare_queryable("bench/bare", zenoh.handlers.FifoChannel(1024))
while True:
    query = q.recv()
    with query:
        query.payload.to_bytes()  # take delivery of the payload, as any receiver must
        query.reply(query.key_expr, b"ok")
"""


def _senders(config: RunConfig, count: int, seconds: float, send) -> float:
    sessions = [open_client(config.zenoh) for _ in range(count)]
    done = [0] * count
    deadline = time.monotonic() + seconds

    def loop(i: int) -> None:
        while time.monotonic() < deadline:
            if send(sessions[i], i):
                done[i] += 1

    threads = [threading.Thread(target=loop, args=(i,)) for i in range(count)]
    start = time.monotonic()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    elapsed = time.monotonic() - start
    for session in sessions:
        session.close()
    return sum(done) / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learners", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--megabytes", type=float, default=1.0)
    parser.add_argument("--port", type=int, default=17999)
    args = parser.parse_args()
    config = RunConfig(run_id="bench-archive", archive={"kind": "priority", "capacity": 10},
                       zenoh={"listen": [f"tcp/127.0.0.1:{args.port}"]}, logging={"snapshot_interval_s": 5})
    keys = RunKeys(config.run_id)
    weights = np.random.default_rng(0).standard_normal(int(args.megabytes * 2**20 / 4)).astype(np.float32)
    state = protocol.tensor_dict({"policy.weights": weights})
    payload = bytes(int(args.megabytes * 2**20))
    router = open_router(config.zenoh)
    with tempfile.TemporaryDirectory() as tmp:
        config_path = save_config(config, Path(tmp) / "config.yaml")
        archive = subprocess.Popen([sys.executable, "-m", "pdo.archive_service.worker", "--config", str(config_path)],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        bare = subprocess.Popen([sys.executable, "-c", BARE_SERVER, config.zenoh.listen[0]])
        try:
            probe = open_client(config.zenoh)
            for _ in range(100):
                try:
                    request(probe, keys.archive_stats, None, ArchiveStatsReply, timeout=1.0)
                    break
                except TransportError:
                    time.sleep(0.2)
            probe.close()
            rng = np.random.default_rng(1)

            def submit(session, i: int) -> bool:
                info = EliteInfo(id=uuid.uuid4().hex, fitness=float(rng.normal()), learner=i)
                message = AgentSubmission(request_id=info.id, info=info, state=state)
                return request(session, keys.archive_submit, message, SubmitReply, timeout=30.0) is not None

            def bare_get(session, i: int) -> bool:
                return any(r.ok is not None for r in session.get("bench/bare", payload=payload, timeout=30.0))

            archive_rate = _senders(config, args.learners, args.seconds, submit)
            bare_rate = _senders(config, args.learners, args.seconds, bare_get)
        finally:
            archive.terminate()
            bare.kill()
            archive.wait()
            router.close()
    table = Table(title=f"{args.learners} senders, {args.megabytes:g} MB payloads, {args.seconds:g} s each")
    for column in ("measure", "per second", "MB/s", "ratio", "target"):
        table.add_column(column, justify="right")
    table.add_row("bare Zenoh query, 1 MB payload (baseline)", f"{bare_rate:.1f}", f"{bare_rate * args.megabytes:.0f}",
                  "1.00", "")
    table.add_row("archive submissions (decode, validate, insert, journal, reply)", f"{archive_rate:.1f}",
                  f"{archive_rate * args.megabytes:.0f}", f"{archive_rate / bare_rate:.2f}", ">= 0.5")
    Console(width=140).print(table)


if __name__ == "__main__":
    main()
