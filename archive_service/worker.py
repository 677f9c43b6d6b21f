"""Archive process entry point.

    python -m pdo.archive_service.worker --config RUN_DIR/config.yaml [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path

from pdo.config_loader import load_config

from .service import run_archive_service


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="pdo.archive_service.worker", description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, type=Path)
    parser.add_argument("--connect", action="append")
    parser.add_argument("--run-dir", type=Path)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s archive %(levelname)s %(message)s")
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    run_archive_service(load_config(args.config), args.run_dir or args.config.parent, args.connect, stop)


if __name__ == "__main__":
    main()
