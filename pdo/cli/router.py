"""``pdo router``: a Zenoh router of this host's own, peered with the run's router.

A multi-host run has one router per host: the workers of a host connect to their local router,
and the routers peer with each other, so each host keeps one connection across the network
instead of one per worker. The coordinator's session is the first router; this command starts
the others (a zenoh-python session in router mode, as the coordinator's is: no zenohd needed).

    pdo router --listen tcp/0.0.0.0:7447 --connect tcp/COORDINATOR_HOST:7447
    pdo worker --connect tcp/127.0.0.1:7447 --role learner       # on the same host

It routes what it is given and stores nothing. With the run's access control on, the routers
authenticate each other with the TLS files of deploy/ (``--zenoh-config``); see deploy/README.md.
Where the hosts share the run directory (a Slurm job, deploy/slurm/), ``--shared-run-dir RUN_DIR``
instead: this router logs in at the coordinator's as the run's ``router`` user and admits only
clients that log in with one of the run's users (its usrpwd dictionary, from RUN_DIR/access/).
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path

from pdo.config import ZenohConfig
from pdo.records.run_dir import RunDir
from pdo.wire import access
from pdo.wire.transport import Login, RouterAccess, RouterStartError, open_router


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", required=True, metavar="ENDPOINT",
                        help="endpoint this router listens on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to peer with, e.g. the coordinator's tcp/HOST:7447 (repeatable)")
    parser.add_argument("--zenoh-config", type=Path, help="a Zenoh JSON5 file (TLS keys, deploy/zenoh/router.json5)")
    parser.add_argument("--shared-run-dir", type=Path, metavar="RUN_DIR",
                        help="the run directory, shared with the coordinator's host: log in with the run's "
                             "router user, admit only the run's users (RUN_DIR/access/)")
    parser.add_argument("--wait", type=float, default=60.0, metavar="SECONDS",
                        help="with --shared-run-dir: how long to wait for the coordinator to write the run's "
                             "credentials (default: 60)")


def _run_access(run_dir: Path, wait_s: float, stop: threading.Event) -> tuple[RouterAccess, Login]:
    """The run's dictionary (for this router's clients) and its router login, once the coordinator
    has written them (it may start after this router)."""
    credentials, dictionary = RunDir(run_dir).credentials, RunDir(run_dir).dictionary
    deadline = time.monotonic() + wait_s
    while not (credentials.exists() and dictionary.exists()):
        if time.monotonic() > deadline or stop.is_set():
            raise SystemExit(f"pdo router: no run credentials in {RunDir(run_dir).access} after {wait_s:.0f} s "
                             "(is the coordinator up with --shared-run-dir, and the folder shared with this host?)")
        time.sleep(0.5)
    return RouterAccess(None, dictionary.resolve()), access.load_login(credentials, "router")


def command(args: argparse.Namespace) -> int:
    zconfig = ZenohConfig(listen=args.listen, connect=args.connect, config_file=args.zenoh_config)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    access_, login = _run_access(args.shared_run_dir, args.wait, stop) if args.shared_run_dir else (None, None)
    try:
        session = open_router(zconfig, access=access_, connect=zconfig.connect, login=login)
    except RouterStartError as exc:  # a port in use: one line, not Zenoh's traceback
        raise SystemExit(f"pdo router: {exc}") from None
    try:
        peers = ", ".join(zconfig.connect) or "no other router yet"
        print(f"pdo router: listening on {', '.join(zconfig.listen)}; peered with {peers}", flush=True)
        stop.wait()
    finally:
        session.close()
    return 0
