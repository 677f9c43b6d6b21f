"""Archive submissions per second for 1 MB learner states from many simulated learners, against the
same payloads through bare Zenoh queries (a queryable that only takes delivery and answers) in the same run.

    python bench/archive_throughput.py [--learners 16 --seconds 6 --rounds 3 --hidden 256]

Both sides are built alike, so the ratio is the archive's own cost: a router session in this
process, the receiver in a separate process, ``--learners`` sender threads each with its own
client session, and every request a distinct encoded ``AgentSubmission`` (new id, random
fitness). The senders encode one submission up front and splice a fresh id and fitness into
its bytes per request (one copy; checked byte-identical to ``protocol.encode``), so both sides'
senders cost the same and little: a learner encodes its own state in its own process, not on the
receiver's cores. The bare receiver copies the payload out of Zenoh and answers a fixed
``SubmitReply``; the archive decodes, validates (dtype, shape, byte count, finiteness), inserts,
journals (fsync) and answers. The archive is a priority queue of 10 with random fitnesses, so
most submissions are rejected on merit, as in a long run. The sides alternate for ``--rounds``
rounds (order flipped every round, so drift on a shared machine cancels); the median is reported.
A third side shows what senders that encode every submission in full (``protocol.encode``, as a
learner does) get from the archive on this shared 2-core machine. Target: archive >= 0.8 x bare (issue 14; 0.5 before).
"""

from __future__ import annotations

import argparse
import os
import statistics
import struct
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

from pdo.agent.schema import AgentSchema
from pdo.config import RunConfig
from pdo.config.loader import save_config
from pdo.wire import protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import AgentSubmission, ArchiveStatsReply, EliteInfo, SubmitReply
from pdo.wire.transport import TransportError, open_client, open_router, request

BARE_KEY = "bench/bare"
BARE_SERVER = """
import sys, zenoh, json
from pdo.wire import protocol
from pdo.wire.protocol import SubmitReply
reply = protocol.encode(SubmitReply(request_id="bare", elite_id="bare", inserted=False))
c = zenoh.Config()
c.insert_json5("mode", '"client"'); c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
q = s.declare_queryable(sys.argv[2], zenoh.handlers.FifoChannel(1024))
while True:
    query = q.recv()
    with query:
        query.payload.to_bytes()  # take delivery of the payload, as any receiver must
        query.reply(query.key_expr, reply)
"""


class SplicedSubmissions:
    """Distinct encoded submissions at the cost of one copy each: a template's bytes with a new id
    (twice: request id and elite id) and fitness written over placeholders at known offsets."""

    ID = "feedfacecafebeef" * 2
    FITNESS = 0.123456789012345

    def __init__(self, state: protocol.TensorDict, rng: np.random.Generator) -> None:
        self.rng = rng
        info = EliteInfo(id=self.ID, fitness=self.FITNESS, learner=0)
        self.template = protocol.encode(AgentSubmission(request_id=self.ID, info=info, state=state))
        first = self.template.find(self.ID.encode())
        ids = [first, self.template.find(self.ID.encode(), first + 1)]
        fitness = self.template.find(b"\xcb" + struct.pack(">d", self.FITNESS))
        if min(*ids, fitness) < 0 or self.template.count(self.ID.encode()) != 2:
            raise RuntimeError("the placeholders are not where the encoding should put them")
        self.cuts = sorted([(i, i + len(self.ID), "id") for i in ids] + [(fitness + 1, fitness + 9, "fitness")])

    def next(self) -> tuple[bytes, str, float]:
        new_id, fitness = uuid.uuid4().hex, float(self.rng.normal())
        view, pieces, at = memoryview(self.template), [], 0
        for begin, end, what in self.cuts:
            pieces += (view[at:begin], new_id.encode() if what == "id" else struct.pack(">d", fitness))
            at = end
        pieces.append(view[at:])
        return b"".join(pieces), new_id, fitness


def _send(session, key: str, payload: bytes) -> SubmitReply:
    for reply in session.get(key, payload=payload, timeout=30.0):
        if reply.ok is not None:
            return protocol.decode(reply.ok.payload.to_bytes(), SubmitReply)
    raise TransportError(f"{key}: no reply")


def _cpu_seconds(pid: int) -> float:
    """user + system CPU of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def senders(open_session, count: int, seconds: float, send) -> float:
    """Requests per second of ``count`` threads, each with its own session from ``open_session()``,
    calling ``send(session, index)`` in a loop for ``seconds``."""
    sessions = [open_session() for _ in range(count)]
    done = [0] * count
    deadline = time.monotonic() + seconds

    def loop(i: int) -> None:
        while time.monotonic() < deadline:
            send(sessions[i], i)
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
    parser.add_argument("--seconds", type=float, default=6.0, help="per side and round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--hidden", type=int, default=256,
                        help="units of each of the two hidden layers: the size of an agent (the archive refuses "
                             "anything but the run's layout)")
    parser.add_argument("--port", type=int, default=17999)
    args = parser.parse_args()
    config = RunConfig(run_id="bench-archive", archive={"kind": "priority", "capacity": 10},
                       learner={"ppo": {"hidden_sizes": [args.hidden, args.hidden]}},
                       zenoh={"listen": [f"tcp/127.0.0.1:{args.port}"], "coordinator_timeout_s": None,
                              "access_control": False},
                       logging={"snapshot_interval_s": 5})  # no coordinator here: the archive must not time out
    keys = RunKeys(config.run_id)
    rng0 = np.random.default_rng(0)
    # the run's layout, filled with noise in (0, 1]: inside every bound of pdo/agent/sense.py (counts and
    # learning rates > 0, second moments >= 0), so that the archive admits it on its merit
    example = AgentSchema.for_run(config).example()
    state = protocol.tensor_dict({k: (rng0.uniform(1e-3, 1.0, v.shape).astype(v.dtype) if v.dtype.kind == "f" else v)
                                  for k, v in example.items()})
    megabytes = sum(len(t.data) for t in state.values()) / 2**20
    rng = np.random.default_rng(1)
    spliced = SplicedSubmissions(state, rng)
    payload, new_id, fitness = spliced.next()
    check = protocol.decode(payload, AgentSubmission)
    assert check.request_id == check.info.id == new_id and check.info.fitness == fitness
    assert protocol.encode(check) == payload  # a spliced payload is exactly what a learner would send

    def to_archive(session, i: int) -> None:
        _send(session, keys.archive_submit_from("learner", 0), spliced.next()[0])  # the spliced agent's learner

    def to_bare(session, i: int) -> None:
        _send(session, BARE_KEY, spliced.next()[0])

    def encoding_to_archive(session, i: int) -> None:
        info = EliteInfo(id=uuid.uuid4().hex, fitness=float(rng.normal()), learner=i)
        request(session, keys.archive_submit_from("learner", i), AgentSubmission(request_id=info.id, info=info,
                                                                                  state=state),
                SubmitReply, timeout=30.0)

    router = open_router(config.zenoh)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        config_path = save_config(config, Path(tmp) / "config.yaml")
        archive = subprocess.Popen([sys.executable, "-m", "pdo.archive_service.worker", "--config", str(config_path)],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        bare = subprocess.Popen([sys.executable, "-c", BARE_SERVER, config.zenoh.listen[0], BARE_KEY])
        try:
            probe = open_client(config.zenoh)
            for key, reply_type, message in ((keys.archive_stats, ArchiveStatsReply, None),
                                             (BARE_KEY, SubmitReply, check)):
                for _ in range(100):
                    try:
                        request(probe, key, message, reply_type, timeout=1.0)
                        break
                    except TransportError:
                        time.sleep(0.2)
            probe.close()
            sides = {"archive": (to_archive, archive.pid), "bare": (to_bare, bare.pid),
                     "encoding": (encoding_to_archive, archive.pid)}
            for round_index in range(args.rounds):
                order = ("archive", "bare", "encoding")
                order = order if round_index % 2 == 0 else order[::-1]
                row = {}
                for side in order:
                    send, pid = sides[side]
                    cpu_before = (_cpu_seconds(os.getpid()), _cpu_seconds(pid))
                    rate = senders(lambda: open_client(config.zenoh), args.learners, args.seconds, send)
                    messages = rate * args.seconds
                    row[side] = (rate, *((_cpu_seconds(p) - c) / messages * 1e3
                                         for p, c in zip((os.getpid(), pid), cpu_before, strict=True)))
                rows.append(row)
        finally:
            archive.terminate()
            bare.kill()
            archive.wait()
            router.close()
    table = Table(title=f"{args.learners} senders, {megabytes:.2f} MB submissions of {len(state)} tensors, "
                        f"{args.seconds:g} s per side "
                        "and round; CPU per message: senders + router process, receiver process")
    columns = ("round", "bare/s (baseline)", "archive/s", "ratio", "target", "CPU ms bare", "CPU ms archive",
               "archive/s, senders encode")
    for column in columns:
        table.add_column(column, justify="right")
    ratios = []
    for index, row in enumerate(rows):
        (bare_rate, *bare_cpu), (archive_rate, *archive_cpu) = row["bare"], row["archive"]
        ratios.append(archive_rate / bare_rate)
        table.add_row(str(index + 1), f"{bare_rate:.0f}", f"{archive_rate:.0f}", f"{ratios[-1]:.2f}", ">= 0.8",
                      "{:.2f} + {:.2f}".format(*bare_cpu), "{:.2f} + {:.2f}".format(*archive_cpu),
                      f"{row['encoding'][0]:.0f}")
    def median(side: str, column: int) -> float:
        return statistics.median(row[side][column] for row in rows)

    table.add_row("median", f"{median('bare', 0):.0f}", f"{median('archive', 0):.0f}",
                  f"{statistics.median(ratios):.2f}", ">= 0.8",
                  f"{median('bare', 1):.2f} + {median('bare', 2):.2f}",
                  f"{median('archive', 1):.2f} + {median('archive', 2):.2f}", f"{median('encoding', 0):.0f}")
    Console(width=140).print(table)


if __name__ == "__main__":
    main()
