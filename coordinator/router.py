"""``pdo router``: a Zenoh router of this host's own, peered with the run's router.

A multi-host run has one router per host: the workers of a host connect to their local router,
and the routers peer with each other, so each host keeps one connection across the network
instead of one per worker. The coordinator's session is the first router; this command starts
the others (a zenoh-python session in router mode, as the coordinator's is: no zenohd needed).

    pdo router --listen tcp/0.0.0.0:7447 --connect tcp/COORDINATOR_HOST:7447
    pdo worker --connect tcp/127.0.0.1:7447 --role learner       # on the same host

It routes what it is given and stores nothing. With the run's access control on, the routers
authenticate each other with the TLS files of deploy/ (``--zenoh-config``); see deploy/README.md.
"""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from pdo.config import ZenohConfig
from pdo.transport import RouterStartError, open_router


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", required=True, metavar="ENDPOINT",
                        help="endpoint this router listens on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to peer with, e.g. the coordinator's tcp/HOST:7447 (repeatable)")
    parser.add_argument("--zenoh-config", type=Path, help="a Zenoh JSON5 file (TLS keys, deploy/zenoh/router.json5)")


def command(args: argparse.Namespace) -> int:
    zconfig = ZenohConfig(listen=args.listen, connect=args.connect, config_file=args.zenoh_config)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    try:
        session = open_router(zconfig, connect=zconfig.connect)
    except RouterStartError as exc:  # a port in use: one line, not Zenoh's traceback
        raise SystemExit(f"pdo router: {exc}") from None
    try:
        peers = ", ".join(zconfig.connect) or "no other router yet"
        print(f"pdo router: listening on {', '.join(zconfig.listen)}; peered with {peers}", flush=True)
        stop.wait()
    finally:
        session.close()
    return 0
