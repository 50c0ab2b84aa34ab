"""Helpers for tests, benchmarks and tools that run the driver and the simulator on one host.

Other programs may publish on LCM's default multicast group and use well-known ports, so every test uses a
private LCM URL (:func:`unique_lcm_url`) and servers bind port 0.
"""

from __future__ import annotations

import socket

LCM_TEST_GROUP = "239.255.76.67"


def free_udp_port() -> int:
    """A UDP port that no socket of this host is bound to at the moment of the call."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    """A TCP port that no socket of this host is bound to at the moment of the call."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def unique_lcm_url() -> str:
    """``udpm://239.255.76.67:<free port>?ttl=0``: multicast kept on this host, on a port nobody else uses."""
    return f"udpm://{LCM_TEST_GROUP}:{free_udp_port()}?ttl=0"
