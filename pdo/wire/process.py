"""What every worker process does around its role: arguments, logging, signals, session, liveliness."""

from __future__ import annotations

import argparse
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from pdo.config import RunConfig
from pdo.config.loader import load_config
from pdo.wire import access
from pdo.wire.bus import Bus
from pdo.wire.keys import RunKeys
from pdo.wire.message_caps import set_message_caps
from pdo.wire.transport import ZenohBus, open_client
from pdo.wire.wiring import hold_liveliness, watch_liveliness

log = logging.getLogger(__name__)


def worker_arguments(prog: str, description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--config", required=True, type=Path, help="the run's resolved config.yaml")
    parser.add_argument("--connect", action="append", help="router endpoint(s), e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--run-dir", type=Path, help="default: the config file's folder")
    return parser


class CoordinatorWatch:
    """Sets ``stop`` once the run has had no live coordinator for ``timeout`` seconds.

    Workers run in sessions of their own, so a coordinator that crashed (or a worker that
    started after the run ended, or missed its stop command) would otherwise leave them
    running forever. The clock starts at construction: a worker waits that long for a
    coordinator that is not up yet."""

    def __init__(self, bus: Bus, keys: RunKeys, stop: threading.Event, timeout: float, role: str = "learner") -> None:
        self.stop, self.timeout = stop, timeout
        self.present = False
        self._changed = time.monotonic()
        self._closed = threading.Event()
        self._tokens = watch_liveliness(bus, role, keys, self._on_change, of="coordinator")
        self._thread = threading.Thread(target=self._watch, name="coordinator-watch", daemon=True)
        self._thread.start()

    def _on_change(self, _key: str, alive: bool) -> None:  # a transport thread: record only
        self.present = alive
        self._changed = time.monotonic()

    def _watch(self) -> None:
        while not self._closed.wait(min(1.0, self.timeout / 4)):
            if not self.present and time.monotonic() - self._changed > self.timeout:
                log.warning("no coordinator for %.0f s: stopping", self.timeout)
                self.stop.set()
                return

    def close(self) -> None:
        self._closed.set()
        self._thread.join()
        self._tokens.close()


def apply_message_caps(config: RunConfig) -> None:
    """The run's ``zenoh.message_caps`` for every port of this process (pdo/wire/protocol.py)."""
    caps = config.zenoh.message_caps
    set_message_caps(*(int(mib * (1 << 20)) for mib in (caps.small_mib, caps.state_sample_mib,
                                                                  caps.lockstep_mib)))


def run_worker(args: argparse.Namespace, role: str, index: int,
               body: Callable[[RunConfig, Path, Bus, threading.Event], None]) -> None:
    """Load the config, stop cleanly on SIGTERM/SIGINT, hold a liveliness token while ``body`` runs.

    The role's ``body`` gets the process's :class:`pdo.wire.bus.Bus` on Zenoh, never the session."""
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {role} {index} %(levelname)s %(message)s")
    config = load_config(args.config)
    apply_message_caps(config)
    if role in ("learner", "diversifier"):
        import torch

        torch.set_num_threads(config.learner.torch_threads)
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    run_dir = args.run_dir or args.config.parent
    # the coordinator's per-run credentials, where it wrote them (pdo.wire.access); none: certificates or no ACL
    credentials = access.login(run_dir, role, index) if config.zenoh.access_control else None
    bus = ZenohBus(open_client(config.zenoh, args.connect, credentials))
    keys = RunKeys(config.run_id)
    token = hold_liveliness(bus, role, keys, index)
    timeout = config.zenoh.coordinator_timeout_s
    watch = CoordinatorWatch(bus, keys, stop, timeout, role) if timeout else None
    try:
        body(config, run_dir, bus, stop)
    finally:
        if watch is not None:
            watch.close()
        token.close()
        bus.close()
