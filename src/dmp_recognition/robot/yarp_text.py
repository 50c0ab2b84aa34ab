"""Pure-Python client of YARP's text carrier: name-server lookup, ``CONNECT``, ``d`` RPC, ``do`` streaming.

Protocol (YARP protocol documentation; see shared notes icub_yarp.md):

- name server: TCP to the address in the YARP conf file; ``CONNECT <client>`` -> ``Welcome <client>``, then
  ``d`` + ``query <port>`` -> ``registration name <port> ip <host> port <n> type <carrier>`` and
  ``*** end of message`` (only the end line when the port is unknown). Legacy form: ``NAME_SERVER query <port>``.
- port: ``CONNECT <client>`` -> ``Welcome <client>`` (``CONNACK`` adds an ``<ACK>`` line after each reply and
  after ``q``); ``d\\n<bottle>\\n`` and ``do\\n<bottle>\\n`` are both answered by ports that have a replier
  (YARP 3.12 controlboards answer ``do`` like ``d``), by neither on plain readers; ``q\\n`` closes. Lines end in
  ``\\r\\n``.
- one connection per sender name: a second ``CONNECT`` with a name already connected to the port closes the older
  socket, so every connection needs its own name (:func:`connection_name`).

Every reply is read: before each message, lines that arrived unasked (a late reply, the answer to a ``do``) are
drained and logged as ``stale``. Every socket operation has a timeout. After a timeout or a closed socket the
connection is dropped and the next call reconnects through the name server. Every line sent and received, and
every failure, goes to the :class:`~dmp_recognition.robot.backend.CommandLog`.

Name server address (YARP 3): the folder ``$YARP_CONFIG_HOME``, else ``$XDG_CONFIG_HOME/yarp``, else
``~/.config/yarp``; the namespace ``$YARP_NAMESPACE``, else the first word of ``yarp_namespace.conf`` in that
folder, else ``/root``; the file ``yarp.conf`` for ``/root``, else the namespace with every non-alphanumeric
character replaced by ``_`` plus ``.conf`` (``/icub`` -> ``_icub.conf``), holding ``<ip> <port> [yarp]``.
"""

from __future__ import annotations

import itertools
import os
import re
import select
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


def yarp_config_dir() -> Path:
    """YARP 3 configuration folder: ``$YARP_CONFIG_HOME``, else ``$XDG_CONFIG_HOME/yarp``, else ``~/.config/yarp``."""
    if os.environ.get("YARP_CONFIG_HOME"):
        return Path(os.path.expanduser(os.environ["YARP_CONFIG_HOME"]))
    if os.environ.get("XDG_CONFIG_HOME"):
        return Path(os.path.expanduser(os.environ["XDG_CONFIG_HOME"])) / "yarp"
    return Path(os.path.expanduser("~/.config/yarp"))


def yarp_namespace(config_dir: Path | None = None) -> str:
    """Namespace: ``$YARP_NAMESPACE``, else the first word of ``yarp_namespace.conf``, else ``/root``."""
    if os.environ.get("YARP_NAMESPACE", "").strip():
        return os.environ["YARP_NAMESPACE"].strip()
    f = (config_dir or yarp_config_dir()) / "yarp_namespace.conf"
    if f.is_file():
        words = f.read_text(encoding="utf-8", errors="replace").split()
        if words:
            return words[0]
    return "/root"


def namespace_conf_name(namespace: str) -> str:
    """Conf file of a namespace: ``yarp.conf`` for ``/root``, else non-alphanumerics as ``_`` + ``.conf``."""
    if namespace == "/root":
        return "yarp.conf"
    return re.sub(r"[^A-Za-z0-9]", "_", namespace) + ".conf"


def yarp_conf_path(namespace: str | None = None, config_dir: Path | None = None) -> Path:
    """The file YARP 3 reads the name server address of ``namespace`` (default: the current one) from."""
    d = config_dir or yarp_config_dir()
    return d / namespace_conf_name(namespace or yarp_namespace(d))


def read_yarp_conf(path=None, namespace: str | None = None) -> tuple:
    """(host, port) of the name server from a YARP conf file (``<ip> <port> [yarp]``).

    ``path`` given: that file; else the YARP 3 lookup of ``namespace`` (see the module docstring). Raises
    YarpError naming the file when it is missing or its content is not ``<ip> <port>``.
    """
    p = Path(os.path.expanduser(str(path))) if path else yarp_conf_path(namespace or None)
    if not p.is_file():
        ns = "" if path else f" (namespace {namespace or yarp_namespace()})"
        raise YarpError(f"no YARP conf file {p}{ns}; run 'yarp conf <ip> <port>' or set yarp.name_server.host/port")
    words = p.read_text(encoding="utf-8", errors="replace").split()
    try:
        port = int(words[1])
    except (IndexError, ValueError):
        raise YarpError(f"{p}: expected '<ip> <port> [yarp]' (e.g. '192.168.0.3 10000 yarp')") from None
    if not 0 < port < 65536:
        raise YarpError(f"{p}: port {port} out of range 1..65535")
    return words[0], port


_INSTANCE = itertools.count(1)


def instance_name(base: str) -> str:
    """``<base>/<pid>`` for the first backend of this process, ``<base>/<pid>-<k>`` for the k-th."""
    k = next(_INSTANCE)
    base = "/" + base.strip("/")
    return f"{base}/{os.getpid()}" + ("" if k == 1 else f"-{k}")


def connection_name(instance: str, key: str, role: str) -> str:
    """Sender name of one connection: ``<instance>/<key>/<role>`` (e.g. ``/dmp_recognition/icub_controller/
    4242/head/stop``), unique per (process, part, role) so YARP never closes one connection for another."""
    return f"{instance}/{key}/{role}"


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

    def __init__(
        self,
        contact: Contact,
        client_name: str,
        timeout: float,
        connect_timeout: float,
        ack: bool = False,
        log: CommandLog | None = None,
    ):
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
            raise YarpProtocolError(
                f"{self.label} answered {line!r} to CONNECT (expected 'Welcome ...'): "
                f"not a YARP port speaking the text carrier?"
            )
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
            self._fail(f"send timed out after {self.timeout} s")
            raise YarpTimeout(f"{self.label}: send timed out after {self.timeout} s") from None
        except OSError as e:
            self._fail(f"connection lost while sending ({e})")
            raise YarpConnectionClosed(f"{self.label}: connection lost while sending ({e})") from None

    def _fail(self, why: str) -> None:
        """Log a failure of this connection (as ``fail`` with the sender name) and drop the socket."""
        self.log.add("fail", self.contact.name, f"{self.client_name}: {why}")
        self.close(send_quit=False)

    def drain(self) -> list:
        """Read and log (as ``stale``) every line that arrived unasked; returns them. Closes on EOF."""
        out = []
        while self._sock is not None:
            while b"\n" in self._buf:
                line, self._buf = self._buf.split(b"\n", 1)
                text = line.decode("utf-8", errors="replace").rstrip("\r")
                self.log.add("stale", self.contact.name, text)
                out.append(text)
            try:
                ready, _, _ = select.select([self._sock], [], [], 0)
            except (OSError, ValueError):
                ready = []
            if not ready:
                break
            try:
                chunk = self._sock.recv(4096)
            except OSError as e:
                self._fail(f"connection lost ({e})")
                break
            if not chunk:
                self._fail("the peer closed the connection")
                break
            self._buf += chunk
        return out

    def readline(self) -> str:
        """Next line from the peer without ``\\r\\n`` (YarpTimeout / YarpConnectionClosed on failure)."""
        while b"\n" not in self._buf:
            if self._sock is None:
                raise YarpConnectionClosed(f"connection to {self.label} is closed")
            try:
                chunk = self._sock.recv(4096)
            except TimeoutError:
                t = self._sock.gettimeout()
                self._fail(f"no reply within {t} s")
                raise YarpTimeout(f"{self.label}: no reply within {t} s") from None
            except OSError as e:
                self._fail(f"connection lost ({e})")
                raise YarpConnectionClosed(f"{self.label}: connection lost ({e})") from None
            if not chunk:
                self._fail("the peer closed the connection")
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

    def rpc(self, text: str, timeout: float | None = None) -> str:
        """Send ``d`` + one bottle line and return the reply line (``<ACK>`` read too under CONNACK).

        ``timeout`` (seconds) overrides the connection's for this reply.
        """
        self.drain()
        self.log.add("sent", self.contact.name, f"d {text}")
        self._send(f"d\n{text}\n")
        if timeout is not None and self._sock is not None:
            self._sock.settimeout(timeout)
        try:
            line = self.readline()
            while line == "<ACK>" or line == "":
                line = self.readline()
            if self.ack:
                self._read_ack()
        finally:
            if timeout is not None and self._sock is not None:
                self._sock.settimeout(self.timeout)
        return line

    def write(self, text: str) -> None:
        """Send ``do`` + one bottle line to a port that does not reply (a plain reader). Any reply that does come
        (ports with a replier answer ``do`` too) is read and logged before the next message."""
        self.drain()
        self.log.add("sent", self.contact.name, f"do {text}")
        self._send(f"do\n{text}\n")

    def close(self, send_quit: bool = True) -> None:
        """Send ``q`` (best effort; under CONNACK wait briefly for its ``<ACK>``) and close the socket."""
        s, self._sock = self._sock, None
        self._buf = b""
        if s is None:
            return
        if send_quit:
            try:
                s.sendall(b"q\n")
                if self.ack:
                    s.settimeout(min(self.timeout, 0.2))
                    s.recv(64)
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

    def __init__(
        self,
        host: str,
        port: int,
        client_name: str,
        timeout: float,
        protocol: str = "connect",
        log: CommandLog | None = None,
    ):
        if protocol not in ("connect", "legacy"):
            raise YarpError(f"name server protocol {protocol!r} not in ('connect', 'legacy')")
        self.host, self.port = host, int(port)
        self.client_name, self.timeout, self.protocol = client_name, float(timeout), protocol
        self.log = log or CommandLog()
        self.conf_lookup: tuple | None = None  # (path or None, namespace or None) when the address came from a conf

    @classmethod
    def from_conf(
        cls,
        path,
        namespace: str | None,
        client_name: str,
        timeout: float,
        protocol: str = "connect",
        log: CommandLog | None = None,
    ) -> NameServerClient:
        """Address from the YARP conf file (re-read before every query, so a name server that came back on
        another address after a restart is found)."""
        host, port = read_yarp_conf(path, namespace)
        c = cls(host, port, client_name, timeout, protocol, log)
        c.conf_lookup = (path, namespace)
        return c

    def _refresh(self) -> None:
        if self.conf_lookup is None:
            return
        try:
            self.host, self.port = read_yarp_conf(*self.conf_lookup)
        except YarpError:
            pass  # keep the last known address

    def query(self, name: str, client_name: str | None = None) -> Contact:
        """Contact of port ``name``; YarpPortNotFound when the name server does not know it.

        ``client_name``: the sender name of this query's connection (default the resolver's own); concurrent
        queries need distinct names (YARP closes an older connection with the same name).
        """
        self._refresh()
        conn = TextConnection(
            Contact("/root", self.host, self.port),
            client_name or self.client_name,
            self.timeout,
            self.timeout,
            log=self.log,
        )
        try:
            if self.protocol == "connect":
                conn.open()
                conn.log.add("sent", "/root", f"d query {name}")
                conn._send(f"d\nquery {name}\n")
            else:
                try:
                    conn._sock = socket.create_connection((self.host, self.port), self.timeout)
                except OSError as e:
                    raise YarpConnectionClosed(
                        f"cannot connect to the name server at {self.host}:{self.port}: {e}"
                    ) from None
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
        raise YarpPortNotFound(
            f"port {name} is not registered on the name server {self.host}:{self.port} "
            f"(is the module running? is the robot prefix right?)"
        )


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

    def __init__(
        self,
        name: str,
        resolver: NameServerClient,
        client_name: str,
        timeout: float,
        connect_timeout: float,
        attempts: int = 2,
        backoff: float = 0.2,
        log: CommandLog | None = None,
        ack: bool = False,
    ):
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
        last: BackendUnavailable | None = None
        for k in range(self.attempts):
            if k:
                time.sleep(self.backoff)
            try:
                contact = self.resolver.query(self.name, self.client_name)
                self._conn = TextConnection(
                    contact, self.client_name, self.timeout, self.connect_timeout, self.ack, self.log
                ).open()
                self.reconnects += 1
                return self._conn
            except BackendUnavailable as e:  # incl. not registered (yet again, after a name-server restart)
                last = e
        assert last is not None  # attempts >= 1, and every failed attempt sets it
        if isinstance(last, YarpPortNotFound):
            raise YarpPortNotFound(f"{last} (after {self.attempts} attempt(s))")
        raise type(last)(f"{self.name}: {last} (after {self.attempts} attempt(s))")

    @property
    def is_connected(self) -> bool:
        """True while a connection is open (it may still turn out dead at the next message)."""
        return self._conn is not None and self._conn.is_open

    def connect(self) -> None:
        """Open the connection now (name-server lookup + handshake) unless open."""
        with self._lock:
            self._ensure()

    def rpc(self, text: str, retry: bool = False, timeout: float | None = None) -> str:
        """RPC one bottle line; ``retry`` reconnects once and resends after a timeout / closed socket (reads
        only: a motion command is never sent twice). ``timeout`` overrides the reply timeout (seconds)."""
        with self._lock:
            conn = self._ensure()
            try:
                return conn.rpc(text, timeout)
            except (YarpTimeout, YarpConnectionClosed):
                self._drop()
                if not retry:
                    raise
            return self._ensure().rpc(text, timeout)

    def try_rpc(self, text: str, timeout: float | None = None, wait: float | None = None) -> str:
        """Like :meth:`rpc` without reconnecting, for a second caller (the stop path): raises YarpTimeout at once
        when another thread holds the connection for longer than ``wait`` seconds (default: the timeout)."""
        if not self._lock.acquire(timeout=self.timeout if wait is None else wait):
            raise YarpTimeout(f"{self.name}: connection busy (a command in flight)")
        try:
            if self._conn is None or not self._conn.is_open:
                raise YarpConnectionClosed(f"{self.name}: not connected")
            try:
                return self._conn.rpc(text, timeout)
            except (YarpTimeout, YarpConnectionClosed):
                self._drop()
                raise
        finally:
            self._lock.release()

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
