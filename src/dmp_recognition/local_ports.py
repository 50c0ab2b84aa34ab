"""Free ports on this host for the servers this package starts itself (ROS masters, relay peers, LCM test URLs,
YARP name servers).

A port found by binding port 0 lies in the kernel's ephemeral range, and until the server binds it the kernel may
give the same port to any socket that sends or connects (a UDP sender's automatic bind, an outgoing TCP
connection); the server then fails with "Address already in use". The ports handed out here lie below that range,
where the kernel never assigns a port by itself, so a port found free stays free unless another program names it
explicitly. Concurrent pytest-xdist workers draw from disjoint slices of that range, and one process hands out a
port again only after it has handed out its whole slice.
"""

from __future__ import annotations

import os
import random
import socket
import threading

LOWEST_PORT = 20000  # above YARP's default (10000) and the ROS master's (11311) and the ports near them
WORKER_SLICES = 16  # pytest-xdist workers gw0..gw15 get disjoint slices; other processes pick by process id
EPHEMERAL_RANGE_FILE = "/proc/sys/net/ipv4/ip_local_port_range"

_lock = threading.Lock()
_handed_out: set[int] = set()
_cursor: int | None = None  # the next port to offer
_rng = random.Random()


def ephemeral_range() -> tuple[int, int]:
    """The kernel's ephemeral port range (first, last), or Linux's default when it cannot be read."""
    try:
        with open(EPHEMERAL_RANGE_FILE) as f:
            first, last = (int(v) for v in f.read().split())
        return first, last
    except (OSError, ValueError):
        return 32768, 60999


def _slice() -> range:
    """This process's slice of [LOWEST_PORT, first ephemeral port)."""
    top = max(ephemeral_range()[0], LOWEST_PORT + WORKER_SLICES * 64)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    index = int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else os.getpid()
    width = (top - LOWEST_PORT) // WORKER_SLICES
    start = LOWEST_PORT + (index % WORKER_SLICES) * width
    return range(start, start + width)


def _bindable(port: int) -> bool:
    """Whether no socket of this host holds ``port``, for UDP and for TCP, on any address."""
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        try:
            with socket.socket(socket.AF_INET, kind) as s:
                s.bind(("", port))
        except OSError:
            return False
    return True


def free_port_block(span: int = 1) -> int:
    """The first of ``span`` consecutive ports that are free for UDP and TCP, below the ephemeral range.

    Ports are handed out in order from a random place in this process's slice, so the ones already given stay
    together and a block still finds room. Once the whole slice has been handed out, the ports given earlier are
    offered again where nothing holds them any more. Raises RuntimeError when no block of ``span`` is free.
    """
    global _cursor
    ports = _slice()
    with _lock:
        base = _cursor if _cursor is not None and _cursor in ports else _rng.randrange(ports.start, ports.stop)
        for _ in range(2):
            for _ in range(len(ports)):
                block = range(base, base + span)
                base = base + 1 if base + 1 < ports.stop else ports.start
                if block.stop > ports.stop or any(p in _handed_out for p in block):
                    continue
                if not all(_bindable(p) for p in block):
                    continue
                _handed_out.update(block)
                _cursor = block.stop if block.stop < ports.stop else ports.start
                return block.start
            _handed_out.clear()  # every port of the slice was handed out: those still in use fail to bind
    raise RuntimeError(f"no {span} consecutive free ports in {ports.start}..{ports.stop - 1}")


def free_port() -> int:
    """One port free for UDP and TCP on every address of this host, below the ephemeral range."""
    return free_port_block(1)
