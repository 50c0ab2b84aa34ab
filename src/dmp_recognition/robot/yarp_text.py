"""Pure-Python client of YARP's text carrier: name-server lookup, ``CONNECT``, ``d`` RPC, ``do`` streaming.

Protocol (YARP protocol documentation; see shared notes icub_yarp.md):

- name server: TCP to the address in the YARP conf file; ``CONNECT <client>`` -> ``Welcome <client>``, then
  ``d`` + ``query <port>`` -> ``registration name <port> ip <host> port <n> type <carrier>`` and
  ``*** end of message`` (only the end line when the port is unknown). Legacy form: ``NAME_SERVER query <port>``.
- port: ``CONNECT <client>`` -> ``Welcome <client>`` (``CONNACK`` adds an ``<ACK>`` line after each message);
  ``d\\n<bottle>\\n`` expects one reply line, ``do\\n<bottle>\\n`` none, ``q\\n`` closes. Lines end in ``\\r\\n``.

Every socket operation has a timeout. After a timeout or a closed socket the connection is dropped (a late reply
would otherwise be read as the answer to the next command) and the next call reconnects through the name server.
Every line sent and received goes to the :class:`~dmp_recognition.robot.backend.CommandLog`.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from dmp_recognition.robot.backend import CommandLog
from dmp_recognition.robot.errors import (
    BackendUnavailable,
    YarpConnectionClosed,
    YarpError,
    YarpPortNotFound,
    YarpProtocolError,
    YarpTimeout,
)

END_OF_MESSAGE = "*** end of message"


@dataclass
class Contact:
    """Where a YARP port listens: name, host, TCP port and registered carrier (any carrier is accepted)."""

    name: str
    host: str
    port: int
    carrier: str = "tcp"


def yarp_conf_candidates() -> list:
    """Files YARP reads the name server address from, in order ($YARP_CONF, ~/.config/yarp, ~/.yarp/conf)."""
    out = []
    if os.environ.get("YARP_CONF"):
        out.append(Path(os.environ["YARP_CONF"]) / "yarp.conf")
    xdg = os.environ.get("XDG_CONFIG_HOME") or os.path.expanduser("~/.config")
    out += [Path(xdg) / "yarp" / "yarp.conf", Path(os.path.expanduser("~/.yarp/conf/yarp.conf"))]
    return out


def read_yarp_conf(path=None) -> tuple:
    """(host, port) of the name server from a YARP conf file (``<ip> <port> [yarp]``).

    Raises YarpError naming the files tried when none exists or the content is not ``<ip> <port>``.
    """
    paths = [Path(os.path.expanduser(str(path)))] if path else yarp_conf_candidates()
    for p in paths:
        if p.is_file():
            words = p.read_text(encoding="utf-8").split()
            try:
                return words[0], int(words[1])
            except (IndexError, ValueError):
                raise YarpError(f"{p}: expected '<ip> <port>' (e.g. '192.168.0.3 10000')") from None
    raise YarpError("no YARP conf file found (tried " + ", ".join(str(p) for p in paths) +
                    "); set yarp.name_server.host/port")


class TextConnection:
    """One text-carrier TCP connection to a YARP port.

    Parameters
    ----------
    contact : Contact
    client_name : str
        Our port name, sent with ``CONNECT``.
    timeout : float
        Seconds for every read/write.
    connect_timeout : float
        Seconds for the TCP connect and the ``Welcome``.
    ack : bool, optional (default: False)
        Use ``CONNACK`` (the peer adds ``<ACK>`` after each message).
    log : CommandLog, optional
    """

    def __init__(self, contact: Contact, client_name: str, timeout: float, connect_timeout: float,
                 ack: bool = False, log: CommandLog | None = None):
        self.contact = contact
        self.client_name = client_name
        self.timeout = float(timeout)
        self.connect_timeout = float(connect_timeout)
        self.ack = ack
        self.log = log or CommandLog()
        self._sock: socket.socket | None = None
        self._buf = b""

    @property
    def label(self) -> str:
        """``<port name> at <host>:<port>``."""
        return f"{self.contact.name} at {self.contact.host}:{self.contact.port}"

    def open(self) -> TextConnection:
        """Connect and complete the ``CONNECT``/``Welcome`` handshake."""
        try:
            self._sock = socket.create_connection((self.contact.host, self.contact.port), self.connect_timeout)
        except OSError as e:
            raise YarpConnectionClosed(f"cannot connect to {self.label}: {e}") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.settimeout(self.connect_timeout)
        self._send(f"{'CONNACK' if self.ack else 'CONNECT'} {self.client_name}\n", log=True)
        line = self.readline()
        if not line.startswith("Welcome"):
            self.close(send_quit=False)
            raise YarpProtocolError(f"{self.label} answered {line!r} to CONNECT (expected 'Welcome ...'): "
                                    f"not a YARP port speaking the text carrier?")
        self._sock.settimeout(self.timeout)
        return self

    @property
    def is_open(self) -> bool:
        """True while the socket is open."""
        return self._sock is not None

    def _send(self, text: str, log: bool = False) -> None:
        if self._sock is None:
            raise YarpConnectionClosed(f"connection to {self.label} is closed")
        if log:
            self.log.add("sent", self.contact.name, text.rstrip("\n"))
        try:
            self._sock.sendall(text.encode("utf-8"))
        except TimeoutError:
            self.close(send_quit=False)
            raise YarpTimeout(f"{self.label}: send timed out after {self.timeout} s") from None
        except OSError as e:
            self.close(send_quit=False)
            raise YarpConnectionClosed(f"{self.label}: connection lost while sending ({e})") from None

    def readline(self) -> str:
        """Next line from the peer without ``\\r\\n`` (YarpTimeout / YarpConnectionClosed on failure)."""
        while b"\n" not in self._buf:
            if self._sock is None:
                raise YarpConnectionClosed(f"connection to {self.label} is closed")
            try:
                chunk = self._sock.recv(4096)
            except TimeoutError:
                t = self._sock.gettimeout()
                self.close(send_quit=False)
                raise YarpTimeout(f"{self.label}: no reply within {t} s") from None
            except OSError as e:
                self.close(send_quit=False)
                raise YarpConnectionClosed(f"{self.label}: connection lost ({e})") from None
            if not chunk:
                self.close(send_quit=False)
                raise YarpConnectionClosed(f"{self.label}: the peer closed the connection")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        text = line.decode("utf-8", errors="replace").rstrip("\r")
        self.log.add("recv", self.contact.name, text)
        return text

    def _read_ack(self) -> None:
        line = self.readline()
        if line != "<ACK>":
            raise YarpProtocolError(f"{self.label}: expected <ACK>, got {line!r}")

    def rpc(self, text: str) -> str:
        """Send ``d`` + one bottle line and return the reply line."""
        self.log.add("sent", self.contact.name, f"d {text}")
        self._send(f"d\n{text}\n")
        line = self.readline()
        while line == "<ACK>" or line == "":
            line = self.readline()
        if self.ack:
            self._read_ack()
        return line

    def write(self, text: str) -> None:
        """Send ``do`` + one bottle line (no reply expected)."""
        self.log.add("sent", self.contact.name, f"do {text}")
        self._send(f"do\n{text}\n")
        if self.ack:
            self._read_ack()

    def close(self, send_quit: bool = True) -> None:
        """Send ``q`` (best effort) and close the socket."""
        s, self._sock = self._sock, None
        self._buf = b""
        if s is None:
            return
        if send_quit:
            try:
                s.sendall(b"q\n")
            except OSError:
                pass
        try:
            s.close()
        except OSError:
            pass


class NameServerClient:
    """Queries a YARP name server for port addresses.

    Parameters
    ----------
    host, port : str, int
        Name server address.
    client_name : str
        Sent with ``CONNECT``.
    timeout : float
        Seconds for connect and every read.
    protocol : str, optional (default: "connect")
        ``connect`` (``CONNECT`` + ``d`` + ``query``) or ``legacy`` (``NAME_SERVER query``).
    log : CommandLog, optional
    """

    def __init__(self, host: str, port: int, client_name: str, timeout: float, protocol: str = "connect",
                 log: CommandLog | None = None):
        if protocol not in ("connect", "legacy"):
            raise YarpError(f"name server protocol {protocol!r} not in ('connect', 'legacy')")
        self.host, self.port = host, int(port)
        self.client_name, self.timeout, self.protocol = client_name, float(timeout), protocol
        self.log = log or CommandLog()

    def query(self, name: str) -> Contact:
        """Contact of port ``name``; YarpPortNotFound when the name server does not know it."""
        conn = TextConnection(Contact("/root", self.host, self.port), self.client_name, self.timeout,
                              self.timeout, log=self.log)
        try:
            if self.protocol == "connect":
                conn.open()
                conn.log.add("sent", "/root", f"d query {name}")
                conn._send(f"d\nquery {name}\n")
            else:
                try:
                    conn._sock = socket.create_connection((self.host, self.port), self.timeout)
                except OSError as e:
                    raise YarpConnectionClosed(f"cannot connect to the name server at {self.host}:{self.port}: "
                                               f"{e}") from None
                conn._sock.settimeout(self.timeout)
                conn._send(f"NAME_SERVER query {name}\n", log=True)
            lines = []
            while True:
                line = conn.readline()
                if line.strip() == END_OF_MESSAGE:
                    break
                lines.append(line)
        except YarpConnectionClosed as e:
            raise YarpConnectionClosed(f"name server {self.host}:{self.port}: {e}") from None
        finally:
            conn.close()
        for line in lines:
            w = line.split()
            if len(w) >= 2 and w[0] == "registration" and w[1] == "name":
                reg = w[2] if len(w) > 2 else ""
                kv = {w[i]: w[i + 1] for i in range(3, len(w) - 1, 2)}
                if reg != name:
                    continue
                if kv.get("ip", "none") == "none" or kv.get("port", "none") in ("none", "0"):
                    break
                try:
                    return Contact(name, kv["ip"], int(kv["port"]), kv.get("type", "tcp"))
                except (KeyError, ValueError):
                    raise YarpProtocolError(f"name server: cannot parse registration {line!r}") from None
        raise YarpPortNotFound(f"port {name} is not registered on the name server {self.host}:{self.port} "
                               f"(is the module running? is the robot prefix right?)")


class YarpPort:
    """A named port reached through the name server, reconnected on demand, thread-safe.

    Parameters
    ----------
    name : str
        Port name (e.g. ``/icub/head/rpc:i``).
    resolver : NameServerClient
    client_name : str
    timeout, connect_timeout : float
        Seconds.
    attempts : int, optional (default: 2)
        Connection attempts per call when not connected.
    backoff : float, optional (default: 0.2)
        Seconds between attempts.
    log : CommandLog, optional
    ack : bool, optional (default: False)
    """

    def __init__(self, name: str, resolver: NameServerClient, client_name: str, timeout: float,
                 connect_timeout: float, attempts: int = 2, backoff: float = 0.2, log: CommandLog | None = None,
                 ack: bool = False):
        self.name, self.resolver, self.client_name = name, resolver, client_name
        self.timeout, self.connect_timeout = timeout, connect_timeout
        self.attempts, self.backoff = max(1, int(attempts)), float(backoff)
        self.log = log or CommandLog()
        self.ack = ack
        self._conn: TextConnection | None = None
        self._lock = threading.Lock()
        self.reconnects = 0

    def _ensure(self) -> TextConnection:
        if self._conn is not None and self._conn.is_open:
            return self._conn
        last: Exception | None = None
        for k in range(self.attempts):
            if k:
                time.sleep(self.backoff)
            try:
                contact = self.resolver.query(self.name)
                self._conn = TextConnection(contact, self.client_name, self.timeout, self.connect_timeout,
                                            self.ack, self.log).open()
                self.reconnects += 1
                return self._conn
            except YarpPortNotFound:
                raise
            except BackendUnavailable as e:
                last = e
        raise type(last)(f"{self.name}: {last} (after {self.attempts} attempt(s))")

    def rpc(self, text: str, retry: bool = False) -> str:
        """RPC one bottle line; ``retry`` reconnects once and resends after a timeout / closed socket (reads
        only: a motion command is never sent twice)."""
        with self._lock:
            conn = self._ensure()
            try:
                return conn.rpc(text)
            except (YarpTimeout, YarpConnectionClosed):
                self._drop()
                if not retry:
                    raise
            return self._ensure().rpc(text)

    def write(self, text: str) -> None:
        """Stream one bottle line with ``do`` (no reply)."""
        with self._lock:
            conn = self._ensure()
            try:
                conn.write(text)
            except (YarpTimeout, YarpConnectionClosed):
                self._drop()
                raise

    def _drop(self) -> None:
        if self._conn is not None:
            self._conn.close(send_quit=False)
            self._conn = None

    def close(self) -> None:
        """Close the connection (sends ``q``)."""
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
