"""Archive process entry point.

    python -m pdo.archive_service.worker --config RUN_DIR/config.yaml [--connect tcp/HOST:7447]
"""

from __future__ import annotations

import sys

from pdo.process import run_worker, worker_arguments

from .service import serve_archive


def main(argv: list[str] | None = None) -> None:
    args = worker_arguments("pdo.archive_service.worker", __doc__.splitlines()[0]).parse_args(argv)
    # the serving thread shares the interpreter with the snapshot writer: hand the GIL over every
    # millisecond (default 5) so that a query waits for the writer at most that long per switch
    sys.setswitchinterval(0.001)
    run_worker(args, "archive", 0, serve_archive)


if __name__ == "__main__":
    main()
