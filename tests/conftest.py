"""Shared test fixtures."""

import pytest

from pdo.wire.transport import free_tcp_ports


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on (for a test's own Zenoh router)."""
    return free_tcp_ports()[0]


@pytest.fixture
def usage_error(capsys):
    """``usage_error(main, argv)``: run a CLI entry point that must fail on the user's input, and return
    its one line of stderr, having checked the exit status 2 (argparse's, and the rest of pdo's)."""

    def run(main, argv) -> str:
        capsys.readouterr()
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2, stop.value.code
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1, lines
        return lines[0]

    return run


@pytest.fixture
def serve_queries():
    """``stop = serve_queries(coordinator)``: answer a coordinator's queries (join, status) from a thread, as
    its run loop does between rounds, until ``stop()`` (call it before closing the coordinator) or the end."""
    import threading

    started = []

    def start(coordinator):
        done = threading.Event()

        def serve():
            while not done.is_set():
                coordinator.ports.server.poll(timeout=0.05)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        started.append((done, thread))

        def stop():
            done.set()
            thread.join()

        return stop

    yield start
    for done, thread in started:
        done.set()
        thread.join()
