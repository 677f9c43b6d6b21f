"""Shared test fixtures."""

import pytest

from pdo.transport import free_tcp_ports


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on (for a test's own Zenoh router)."""
    return free_tcp_ports()[0]
