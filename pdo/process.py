"""What every worker process does around its role: arguments, logging, signals, session, liveliness."""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from collections.abc import Callable
from pathlib import Path

import zenoh

from .config import RunConfig
from .config_loader import load_config
from .keys import RunKeys
from .transport import open_client


def worker_arguments(prog: str, description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--config", required=True, type=Path, help="the run's resolved config.yaml")
    parser.add_argument("--connect", action="append", help="router endpoint(s), e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--run-dir", type=Path, help="default: the config file's folder")
    return parser


def run_worker(args: argparse.Namespace, role: str, index: int,
               body: Callable[[RunConfig, Path, zenoh.Session, threading.Event], None]) -> None:
    """Load the config, stop cleanly on SIGTERM/SIGINT, hold a liveliness token while ``body`` runs."""
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {role} {index} %(levelname)s %(message)s")
    config = load_config(args.config)
    if role in ("learner", "diversifier"):
        import torch

        torch.set_num_threads(config.learner.torch_threads)
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    session = open_client(config.zenoh, args.connect)
    token = session.liveliness().declare_token(RunKeys(config.run_id).alive(role, index))
    try:
        body(config, args.run_dir or args.config.parent, session, stop)
    finally:
        token.undeclare()
        session.close()
