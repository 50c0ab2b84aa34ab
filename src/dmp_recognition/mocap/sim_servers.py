"""Outputs of the VZ4000 device simulator, one per relay: a UDP sender (Astrobee), a TCP server streaming to
every client (KU), and a pseudo-terminal standing in for the serial line. Each has ``open()`` (returns the
``listening`` event's details or None), ``send(data) -> bool`` (False: the line refused the frame whole) and
``close()``."""

from __future__ import annotations

import os
import socket

from dmp_recognition.mocap.errors import SimulatorError

CLIENT_SEND_TIMEOUT_S = 0.2


class UdpOutput:
    """Datagrams to ``host:port``; a lost datagram is not known to the sender (as with the real relay)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, int(port)
        self._sock: socket.socket | None = None

    def open(self) -> dict | None:
        """Create the socket."""
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        return None

    def send(self, data: bytes) -> bool:
        """Send one datagram (errors such as no listener are ignored, as UDP does)."""
        sock = self._sock
        if sock is None:  # closed meanwhile
            return True
        try:
            sock.sendto(data, (self.host, self.port))
        except OSError:
            pass
        return True

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class TcpServerOutput:
    """A TCP server on ``host:port`` (port 0: a free port, see :attr:`port` after :meth:`open`) sending every
    frame to every connected client; a client that does not take a frame within 0.2 s is dropped."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, int(port)
        self._server: socket.socket | None = None
        self.clients: list = []

    def open(self) -> dict | None:
        """Bind and listen; raises :class:`SimulatorError` when the address is taken or invalid."""
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((self.host, self.port))
        except (OSError, OverflowError) as exc:
            s.close()
            raise SimulatorError(f"cannot listen on tcp://{self.host}:{self.port}: {exc}") from exc
        s.listen(8)
        s.setblocking(False)
        self._server = s
        self.port = s.getsockname()[1]
        return {"url": f"tcp://{self.host}:{self.port}", "port": self.port}

    def accept(self) -> None:
        """Take every pending connection."""
        while self._server is not None:
            try:
                c, _ = self._server.accept()
            except OSError:
                return
            c.setblocking(True)
            c.settimeout(CLIENT_SEND_TIMEOUT_S)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append(c)

    def send(self, data: bytes) -> bool:
        """Send to every client (accepting new ones first); False when no client got it."""
        self.accept()
        alive = []
        for c in self.clients:
            try:
                c.sendall(data)
                alive.append(c)
            except OSError:
                c.close()
        self.clients = alive
        return bool(alive)

    def close(self) -> None:
        """Close the clients and the server (idempotent)."""
        for c in self.clients:
            try:
                c.close()
            except OSError:
                pass
        self.clients = []
        if self._server is not None:
            self._server.close()
            self._server = None


class PtyOutput:
    """A pseudo-terminal (raw mode) whose slave stands in for the serial device; with ``link``, a symlink kept
    pointing at the current slave (a new pty on every :meth:`open`, as a re-plugged USB adapter).

    Lines are never split: the rest of a partly taken line is written first next time, and a line the full pty
    cannot take at all is refused whole, as a relay with a small output FIFO drops frames.
    """

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.path: str | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._pending = b""

    def open(self) -> dict | None:
        """Create the pty (and point the link at it)."""
        import tty

        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)
        return {"path": self.path, "link": self.link or ""}

    def _write(self, data: bytes) -> int | None:
        fd = self._master
        if fd is None:  # closed meanwhile
            return None
        try:
            return os.write(fd, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:  # closed meanwhile
            return None

    def send(self, data: bytes) -> bool:
        """Write one line; False when the pty refused it whole."""
        if self._pending:
            n = self._write(self._pending)
            if n is None:
                return True
            self._pending = self._pending[n:]
            if self._pending:
                return False
        n = self._write(data)
        if n is None:
            return True
        if n == 0:
            return False
        self._pending = data[n:]
        return True

    def close(self) -> None:
        """Close both ends (idempotent); the link stays until :meth:`remove_link`."""
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        self._pending = b""

    def remove_link(self) -> None:
        """Remove the link if it still points at this pty."""
        if self.link and os.path.islink(self.link):
            try:
                if self.path is None or os.readlink(self.link) == self.path:
                    os.unlink(self.link)
            except OSError:
                pass
