"""Archive process entry point.

    python -m pdo.archive_service.worker --config RUN_DIR/config.yaml [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

from pdo.config import RunConfig
from pdo.config.user_packages import load_user_packages
from pdo.wire.bus import Bus
from pdo.wire.process import run_worker, worker_arguments

from .service import serve_archive


def main(argv: list[str] | None = None) -> None:
    args = worker_arguments("pdo.archive_service.worker", __doc__.splitlines()[0]).parse_args(argv)
    # the serving thread shares the interpreter with the snapshot writer: hand the GIL over every
    # millisecond (default 5) so that a query waits for the writer at most that long per switch
    sys.setswitchinterval(0.001)
    run_worker(args, "archive", 0, _serve)


def _serve(config: RunConfig, run_dir: Path, bus: Bus, stop: threading.Event) -> None:
    load_user_packages(config.env)  # the archive builds the env once, for the agents' tensor shapes
    serve_archive(config, run_dir, bus, stop)


if __name__ == "__main__":
    main()
