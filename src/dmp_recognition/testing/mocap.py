"""Helpers for tests, benchmarks and tools that run the driver and the simulator on one host.

Other programs may publish on LCM's default multicast group and use well-known ports, so every test uses a
private LCM URL (:func:`unique_lcm_url`) and every server a port from :mod:`dmp_recognition.local_ports`.
"""

from __future__ import annotations

from dmp_recognition.local_ports import free_port

LCM_TEST_GROUP = "239.255.76.67"


def free_udp_port() -> int:
    """A UDP port no socket of this host holds, below the ephemeral range (see :mod:`dmp_recognition.local_ports`)."""
    return free_port()


def free_tcp_port() -> int:
    """A TCP port no socket of this host holds, below the ephemeral range (see :mod:`dmp_recognition.local_ports`)."""
    return free_port()


def unique_lcm_url() -> str:
    """``udpm://239.255.76.67:<free port>?ttl=0``: multicast kept on this host, on a port nobody else uses."""
    return f"udpm://{LCM_TEST_GROUP}:{free_port()}?ttl=0"


class RelayPeer:
    """The relay side of one VZ4000 transport on 127.0.0.1, as the real relays behave: a UDP sender (the Astrobee
    relay), a TCP server that accepts one client (the KU relay), or the master of a pseudo-terminal (a serial line).

    ``cfg`` is the driver's configuration: its transport port / serial device is set to this peer's.
    ``send(data)`` writes bytes as they are; ``send_frame(device_time, mm)`` writes one frame the way that relay
    does (astrobee datagrams over UDP, ASCII lines otherwise; positions in millimetres, device time in seconds).
    """

    def __init__(self, kind: str, cfg) -> None:
        import os
        import socket

        self.kind = kind
        self._os = os
        from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming

        if kind == "udp":
            self.framing: AstrobeeFraming | AsciiLineFraming = AstrobeeFraming()
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            cfg.transport.udp_host, cfg.transport.udp_port = "127.0.0.1", free_udp_port()
            self.target = ("127.0.0.1", cfg.transport.udp_port)
        else:
            self.framing = AsciiLineFraming()
            if kind == "tcp":
                self.server = socket.socket()
                self.server.bind(("127.0.0.1", 0))
                self.server.listen(1)
                cfg.transport.tcp_port = self.server.getsockname()[1]
                self.conn: socket.socket | None = None
            else:
                import tty

                self.master, self.slave = os.openpty()
                tty.setraw(self.slave)
                cfg.transport.serial_port = os.ttyname(self.slave)

    def connect(self, timeout_s: float = 10.0) -> None:
        """TCP: accept the driver's connection; serial: a line end (the driver skips to the first one it sees)."""
        if self.kind == "tcp":
            self.server.settimeout(timeout_s)
            self.conn, _ = self.server.accept()
        elif self.kind == "serial":
            self._os.write(self.master, b"\n")

    def send(self, data: bytes) -> None:
        """Write ``data`` as it is (a UDP datagram is cut at 65,000 bytes)."""
        if self.kind == "udp":
            self.sock.sendto(data[:65_000], self.target)
        elif self.kind == "tcp":
            assert self.conn is not None, "connect() first"
            self.conn.sendall(data)
        else:
            view = memoryview(data)
            while view:
                view = view[self._os.write(self.master, view) :]

    def send_frame(self, device_time: float, mm, tcm=(1, 1, 1), led=(1, 2, 3)) -> None:
        """One frame of markers ``(tcm, led)`` at positions ``mm`` (n × 3, millimetres)."""
        self.send(self.framing.encode(device_time, list(tcm), list(led), mm))

    def close(self) -> None:
        """Close every socket / descriptor of the peer."""
        if self.kind == "udp":
            self.sock.close()
        elif self.kind == "tcp":
            if self.conn is not None:
                self.conn.close()
            self.server.close()
        else:
            self._os.close(self.master)
            self._os.close(self.slave)
