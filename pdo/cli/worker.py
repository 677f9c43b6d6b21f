"""``pdo worker``: join a running run from this host as one role, then become that role's process.

The coordinator answers a join with a role index and the run's config (``JoinReply``); the worker
then execs ``python -m pdo.<role>.worker``. Exit status 3 (:data:`JOIN_REFUSED`): the coordinator
turned it away for good (the run is over, or the role is taken), so systemd does not retry it.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path

import yaml
import zenoh

from pdo.coordinator.supervisor import MODULES
from pdo.records.run_dir import RunDir
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import JoinReply, JoinRequest
from pdo.wire.transport import RefusedError, TransportError, request

from .app import _keys, _session

JOIN_REFUSED = 3  # exit status of a worker the coordinator turned away

#: how long a worker follows a live coordinator's "ask again" (JoinReply.retry_after_s), --wait at least
JOIN_QUEUE_WAIT_S = 600.0


def _join(args: argparse.Namespace) -> tuple[RunKeys, JoinReply]:
    """Ask the coordinator to join, retrying until ``--wait`` runs out (a worker may start first)."""
    join = JoinRequest(role=args.role, host=socket.gethostname(), pid=os.getpid(), requested_index=args.index)
    deadline = time.monotonic() + args.wait
    # a live coordinator that says "ask again" is followed longer than --wait, which is for the router and
    # the coordinator to come up: a host that starts many workers at once (a Slurm node) queues behind its
    # own joins (zenoh.joins_per_host), each wait ending within zenoh.join_hold_s
    queue_deadline = time.monotonic() + max(args.wait, JOIN_QUEUE_WAIT_S)
    while True:
        try:
            shared = None if args.shared_run_dir is None else RunDir(args.shared_run_dir).credentials
            if shared is not None and not shared.exists():  # the coordinator writes them when it starts
                raise TransportError(f"no run credentials at {shared} (yet)")
            session = _session(args.connect, args.zenoh_config, shared, as_user="joiner")
            try:
                keys = _keys(session, args.run_id)
                reply = request(session, keys.coordinator_join, join, JoinReply, timeout=10.0)
            finally:
                session.close()
            # refused for now (other joins still starting up): ask again while --wait lasts
            if reply.accepted or reply.retry_after_s is None or time.monotonic() > queue_deadline:
                return keys, reply
            print(f"pdo worker: {reply.reason}", file=sys.stderr)
            time.sleep(min(max(reply.retry_after_s, 0.5), max(queue_deadline - time.monotonic(), 0.5)))
        except RefusedError as exc:
            raise SystemExit(f"pdo worker: the coordinator refused the request: {exc}") from None
        except (TransportError, zenoh.ZError) as exc:
            if time.monotonic() > deadline:
                raise SystemExit(f"pdo worker: no coordinator to join at {', '.join(args.connect)}: {exc}") from None
            time.sleep(1.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = (
        "The coordinator answers with a role index and the run's config; this process then becomes\n"
        "that worker (python -m pdo.<role>.worker, a fresh interpreter). Exit status 3: the coordinator\n"
        "refused the join (the run is over, or the role is taken); systemd should not retry it.\n\n"
        "example:\n  pdo worker --connect tls/router.example.org:7447 --role learner "
        "--zenoh-config deploy/zenoh/worker.json5")
    parser.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                        help="router endpoint, e.g. tcp/HOST:7447 (repeatable)")
    parser.add_argument("--role", choices=sorted(MODULES), default="learner", help="default: learner")
    parser.add_argument("--run-id", help="the run to join (default: the first run that answers on the router)")
    parser.add_argument("--index", type=int, help="ask for this learner index")
    parser.add_argument("--run-dir", type=Path, help="local folder for checkpoints (default runs/<run>-<host>-...)")
    parser.add_argument("--shared-run-dir", type=Path, metavar="RUN_DIR",
                        help="the coordinator's run directory, seen from this host (a Slurm job's shared "
                             "filesystem; the coordinator runs with --shared-run-dir): log in with the run's "
                             "credentials from it, and write there as a worker of the coordinator's host does")
    parser.add_argument("--zenoh-config", type=Path, metavar="FILE",
                        help="this host's Zenoh JSON5 (TLS, its role's certificate): deploy/zenoh/<role>.json5")
    parser.add_argument("--wait", type=float, default=60.0, metavar="SECONDS",
                        help="how long to wait for the router and the coordinator to come up (default: 60); "
                             "a coordinator that answers 'ask again' is followed for up to 10 minutes")


def command(args: argparse.Namespace) -> int:
    """Ask the coordinator for a role index and the run's config, then become that worker (never returns)."""
    keys, reply = _join(args)
    if not reply.accepted:  # its own exit status, so systemd does not retry (RestartPreventExitStatus)
        print(f"pdo worker: the coordinator refused: {reply.reason}", file=sys.stderr)
        raise SystemExit(JOIN_REFUSED)  # raised, not returned: `python -c "...; worker()"` exits with it too
    if args.shared_run_dir is not None:  # the coordinator's own folder: its config, credentials, layout
        run_dir = args.shared_run_dir
        config_file = RunDir(run_dir).config
    else:
        run_dir = args.run_dir or Path("runs") / f"{keys.run_id}-{socket.gethostname()}-{args.role}-{reply.index}"
        run_dir.mkdir(parents=True, exist_ok=True)
        config = yaml.safe_load(reply.config_yaml)
        # the router's own Zenoh file (its TLS keys) means nothing here: use this host's
        config.setdefault("zenoh", {})["config_file"] = str(args.zenoh_config.resolve()) if args.zenoh_config else None
        config_file = RunDir(run_dir).config
        config_file.write_text(yaml.safe_dump(config, sort_keys=False))
    command = [sys.executable, "-m", MODULES[args.role], "--config", str(config_file), "--run-dir", str(run_dir)]
    if args.role == "learner":
        command += ["--index", str(reply.index), "--start-from-archive"]
    for endpoint in args.connect:
        command += ["--connect", endpoint]
    print(f"joined run {keys.run_id} as {args.role} {reply.index}; run directory {run_dir}", flush=True)
    os.execv(sys.executable, command)  # a fresh interpreter: no Zenoh state carried over
    return 0  # not reached
