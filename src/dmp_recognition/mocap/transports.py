"""Byte transports of the VZ4000 driver: serial (pyserial, including ``socket://`` and ``loop://`` URLs),
TCP client and UDP listener, plus the capped exponential back-off used between reconnection attempts.

A transport has ``open()``, ``read(timeout_s) -> bytes | None`` (None: nothing arrived within the timeout),
``close()`` and ``datagram`` (True when every ``read`` returns one whole datagram). ``read`` raises
:class:`~dmp_recognition.mocap.errors.TransportError` when the connection is lost; the driver then closes the
transport and reopens it after :class:`Backoff` delays. Reads are bounded (``max_read_bytes``).

A serial device path is followed, not just opened: when the path (often a symbolic link, as udev's
``/dev/serial/by-id/...``) names another device than the one being read, or nothing, the line is lost and reopened
through the path. A re-plugged adapter, or a pseudo-terminal created again, can come back under a new device name
while the old name goes to another device; reading on from the old name would miss the new line and read a
stranger's bytes.
"""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time

from dmp_recognition.mocap import serial_pump
from dmp_recognition.mocap.config import ReconnectConfig, TransportConfig
from dmp_recognition.mocap.errors import TransportError

UDP_MAX_DATAGRAM = 65_535
DEVICE_CHECK_S = 0.05  # how often a serial device path is checked to still name the device being read (s)


def device_identity(path: str) -> tuple | None:
    """``(st_dev, st_ino, st_rdev)`` of what ``path`` names (symbolic links followed), None when it names nothing."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return (st.st_dev, st.st_ino, st.st_rdev)


class Backoff:
    """Capped exponential back-off: delays ``initial_s, initial_s*factor, ...`` up to ``max_s`` (seconds).

    It starts small and is capped low: a relay back after an outage is read again within ``max_s``, and a failed
    attempt costs little (a refused loopback connection, a ``stat`` of a missing device path).

    Parameters
    ----------
    initial_s : float, optional (default: 0.02)
    max_s : float, optional (default: 0.1)
    factor : float, optional (default: 2)
    """

    def __init__(self, initial_s: float = 0.02, max_s: float = 0.1, factor: float = 2.0) -> None:
        if initial_s <= 0 or max_s < initial_s or factor < 1:
            raise ValueError("need 0 < initial_s <= max_s and factor >= 1")
        self.initial_s, self.max_s, self.factor = float(initial_s), float(max_s), float(factor)
        self._next = self.initial_s

    @classmethod
    def from_config(cls, rc: ReconnectConfig) -> Backoff:
        """Back-off with the parameters of a :class:`ReconnectConfig`."""
        return cls(rc.initial_s, rc.max_s, rc.factor)

    def next_delay(self) -> float:
        """Delay before the next attempt (s); grows until capped."""
        d = self._next
        self._next = min(self._next * self.factor, self.max_s)
        return d

    def reset(self) -> None:
        """Back to ``initial_s`` (after a successful connection)."""
        self._next = self.initial_s


class UdpListener:
    """Receive datagrams on ``host:port`` (port 0 picks a free port; see :attr:`port` after :meth:`open`)."""

    datagram = True

    def __init__(self, host: str = "0.0.0.0", port: int = 9090, recv_buffer_bytes: int = 1 << 20) -> None:
        self.host, self.requested_port, self.recv_buffer_bytes = host, int(port), int(recv_buffer_bytes)
        self.port: int | None = None
        self._sock: socket.socket | None = None
        self._buf = bytearray(UDP_MAX_DATAGRAM)

    def describe(self) -> str:
        """URL of the socket."""
        return f"udp://{self.host}:{self.port if self.port is not None else self.requested_port}"

    def open(self) -> None:
        """Bind the socket; raises :class:`TransportError`."""
        self.close()
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.recv_buffer_bytes)
            s.bind((self.host, self.requested_port))
        except OSError as exc:
            raise TransportError(f"cannot listen on udp://{self.host}:{self.requested_port}: {exc}") from exc
        self._sock = s
        self.port = s.getsockname()[1]

    def read(self, timeout_s: float) -> bytes | None:
        """One datagram, or None after ``timeout_s`` seconds."""
        if self._sock is None:
            raise TransportError("UDP socket is not open")
        try:
            r, _, _ = select.select([self._sock], [], [], timeout_s)
            if not r:
                return None
            # into one reused buffer, then copy the datagram's size: no 64 kB allocation per datagram (those,
            # made here and freed by the processing thread, fragment the heap and grow the RSS)
            n = self._sock.recv_into(self._buf)
            return bytes(self._buf[:n])
        except OSError as exc:
            raise TransportError(f"UDP receive failed: {exc}") from exc

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class TcpClient:
    """Connect to a TCP server (the KU relay) and read its byte stream.

    ``idle_reconnect_s``: a connection silent for that long (s) is treated as lost (a half-open connection after
    the server host rebooted); None disables it.
    """

    datagram = False

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 12345,
        connect_timeout_s: float = 1.0,
        idle_reconnect_s: float | None = 5.0,
        max_read_bytes: int = 65536,
    ) -> None:
        self.host, self.port = host, int(port)
        self.connect_timeout_s = float(connect_timeout_s)
        self.idle_reconnect_s = idle_reconnect_s
        self.max_read_bytes = int(max_read_bytes)
        self._sock: socket.socket | None = None
        self._buf = bytearray(self.max_read_bytes)
        self._last_data = 0.0

    def describe(self) -> str:
        """URL of the server."""
        return f"tcp://{self.host}:{self.port}"

    def open(self) -> None:
        """Connect; raises :class:`TransportError` (refused, unreachable, timeout)."""
        self.close()
        try:
            s = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:
            raise TransportError(f"cannot connect to tcp://{self.host}:{self.port}: {exc}") from exc
        self._sock = s
        self._last_data = time.monotonic()

    def read(self, timeout_s: float) -> bytes | None:
        """Bytes received (at most ``max_read_bytes``), or None after ``timeout_s`` seconds."""
        if self._sock is None:
            raise TransportError("TCP connection is not open")
        try:
            r, _, _ = select.select([self._sock], [], [], timeout_s)
            if not r:
                if self.idle_reconnect_s is not None and time.monotonic() - self._last_data > self.idle_reconnect_s:
                    raise TransportError(f"no data from tcp://{self.host}:{self.port} for {self.idle_reconnect_s} s")
                return None
            n = self._sock.recv_into(self._buf)  # one reused buffer (see UdpListener.read)
        except OSError as exc:
            raise TransportError(f"TCP receive failed: {exc}") from exc
        data = bytes(self._buf[:n])
        if not data:
            raise TransportError(f"tcp://{self.host}:{self.port} closed the connection")
        self._last_data = time.monotonic()
        return data

    def close(self) -> None:
        """Close the connection (idempotent)."""
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None


class SerialPort:
    """A serial line through pyserial: a device path (``/dev/ttyUSB0``, a pseudo-terminal) or a pyserial URL.

    Device paths are read by a reader process (:mod:`dmp_recognition.mocap.serial_pump`, ``reader="process"``,
    the default) that copies the bytes into a 1 MiB pipe at nice ``reader_nice`` where permitted (default -10),
    so a loaded machine cannot overflow the kernel's
    small tty buffer while the driver's thread waits for the interpreter lock; ``reader="inline"`` reads the
    device in this process with ``select``. URL handlers without a file descriptor (``socket://``, ``loop://``)
    are read in this process, non-blocking, every ``poll_interval_s`` seconds.

    A device path is checked before each open (a missing device fails at once, without starting a reader) and
    every ``DEVICE_CHECK_S`` while reading: when it no longer names the device opened, :meth:`read` raises
    :class:`TransportError` and the driver reopens the line through the path.
    """

    datagram = False
    joins_mid_stream = True  # opening the line while the relay sends: the first bytes are the end of a line
    READERS = ("process", "inline")

    def __init__(
        self,
        port: str = "/dev/ttyUSB0",
        baudrate: int = 115200,
        poll_interval_s: float = 0.001,
        max_read_bytes: int = 65536,
        reader: str = "process",
        open_timeout_s: float = 5.0,
        reader_nice: int = -10,
    ) -> None:
        if reader not in self.READERS:
            raise ValueError(f"reader must be one of {self.READERS}, got {reader!r}")
        self.port, self.baudrate = port, int(baudrate)
        self.poll_interval_s = float(poll_interval_s)
        self.max_read_bytes = int(max_read_bytes)
        self.reader = reader
        self.open_timeout_s = float(open_timeout_s)
        self.reader_nice = int(reader_nice)
        self._buf = bytearray(self.max_read_bytes)
        self._ser = None
        self._fd: int | None = None
        self._proc: subprocess.Popen | None = None
        self._identity: tuple | None = None  # what the device path named when opened
        self._next_check = 0.0
        self._moved: TransportError | None = None  # the path no longer names the device opened

    def describe(self) -> str:
        """Port and baud rate."""
        return f"serial:{self.port}@{self.baudrate}"

    @property
    def is_url(self) -> bool:
        """True for a pyserial URL (``socket://``, ``loop://``, ...), False for a device path."""
        return "://" in self.port

    def open(self) -> None:
        """Open the port; raises :class:`TransportError` (absent device, permission, bad URL)."""
        self.close()
        if not self.is_url:
            self._identity = device_identity(self.port)
            if self._identity is None:
                raise TransportError(f"cannot open serial port {self.port}: [Errno 2] No such file or directory")
        try:
            if self.reader == "process" and not self.is_url:
                self._open_process()
            else:
                self._open_inline()
            self._check_device(force=True)  # the path was re-pointed while the port opened
        except TransportError:
            self.close()
            raise

    def _open_inline(self) -> None:
        import serial

        try:
            ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0, do_not_open=True)
            ser.open()
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportError(f"cannot open serial port {self.port}: {exc}") from exc
        self._ser = ser
        self._fd = None
        if isinstance(ser, serial.Serial) and type(ser).__module__.startswith("serial.serialposix"):
            try:
                self._fd = ser.fileno()
            except (AttributeError, OSError, serial.SerialException):
                self._fd = None

    def _open_process(self) -> None:
        # run the file itself in isolated mode: the child imports only pyserial, so it starts in tens of ms
        cmd = [sys.executable, "-I", serial_pump.__file__, self.port, str(self.baudrate), str(self.reader_nice)]
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        except OSError as exc:
            raise TransportError(f"cannot start the serial reader for {self.port}: {exc}") from exc
        self._proc = proc
        assert proc.stdout is not None  # stdout=PIPE
        fd = proc.stdout.fileno()
        r, _, _ = select.select([fd], [], [], self.open_timeout_s)
        first = os.read(fd, 1) if r else b""
        if first != serial_pump.READY:
            raise TransportError(self._reader_failure("cannot open serial port"))
        os.set_blocking(fd, False)
        self._fd = fd

    def _reader_failure(self, what: str) -> str:
        """Message of a reader process that stopped (its stderr line), after closing it."""
        proc, self._proc, self._fd = self._proc, None, None
        detail = ""
        if proc is not None:
            try:
                proc.kill()
                _, err = proc.communicate(timeout=2.0)
                lines = [x for x in err.decode("utf-8", "replace").strip().splitlines() if not x.startswith("note:")]
                detail = lines[-1] if lines else f"reader exited with code {proc.returncode}"
            except (OSError, subprocess.TimeoutExpired) as exc:
                detail = str(exc)
        if detail.startswith(("cannot open serial port", "serial port")):
            return detail
        return f"{what} {self.port}: {detail or 'reader process ended'}"

    def _check_device(self, force: bool = False) -> None:
        """Raise :class:`TransportError` when the device path no longer names the device opened (checked at most
        every ``DEVICE_CHECK_S`` unless ``force``)."""
        if self._identity is None:
            return
        now = time.monotonic()
        if not force and now < self._next_check:
            return
        self._next_check = now + DEVICE_CHECK_S
        now_names = device_identity(self.port)
        if now_names == self._identity:
            return
        what = "is gone" if now_names is None else "now names another device"
        raise TransportError(f"serial port {self.port} lost: the path {what}")

    def read(self, timeout_s: float) -> bytes | None:
        """Bytes available (at most ``max_read_bytes``), or None after ``timeout_s`` seconds."""
        if self._moved is not None:
            raise self._moved
        try:
            self._check_device()
        except TransportError as exc:  # hand over what the device sent before, then report the loss
            self._moved = exc
            try:
                data = self._read_now(0.0)
            except TransportError:
                data = None
            if data:
                return data
            raise
        return self._read_now(timeout_s)

    def _read_now(self, timeout_s: float) -> bytes | None:
        """One read of the open port (see :meth:`read`)."""
        if self._proc is not None:
            return self._read_process(timeout_s)
        import serial

        if self._ser is None:
            raise TransportError("serial port is not open")
        try:
            if self._fd is not None:
                r, _, _ = select.select([self._fd], [], [], timeout_s)
                if not r:
                    return None
                n = self._ser.in_waiting
                data = self._ser.read(min(max(n, 1), self.max_read_bytes))
                if not data:
                    raise TransportError(f"serial port {self.port} reported data but returned none (disconnected?)")
                return data
            deadline = time.monotonic() + timeout_s
            while True:
                data = self._ser.read(self.max_read_bytes)
                if data:
                    return data
                if time.monotonic() >= deadline:
                    return None
                time.sleep(self.poll_interval_s)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"serial port {self.port} lost: {exc}") from exc

    def _read_process(self, timeout_s: float) -> bytes | None:
        fd = self._fd
        if fd is None:
            raise TransportError("serial port is not open")
        try:
            r, _, _ = select.select([fd], [], [], timeout_s)
            if not r:
                return None
            n = os.readv(fd, [self._buf])  # one reused buffer (see UdpListener.read)
            data = bytes(self._buf[:n])
        except BlockingIOError:
            return None
        except OSError as exc:
            raise TransportError(self._reader_failure(f"serial port lost ({exc}):")) from exc
        if not data:
            raise TransportError(self._reader_failure("serial port lost:"))
        return data

    def write(self, data: bytes) -> None:
        """Write bytes (used by tests on ``loop://``)."""
        if self._ser is None:
            raise TransportError("serial port is not open (or is read by the reader process)")
        self._ser.write(data)

    def close(self) -> None:
        """Close the port / stop the reader process (idempotent)."""
        self._identity = None
        self._moved = None
        if self._proc is not None:
            proc, self._proc, self._fd = self._proc, None, None
            try:
                proc.kill()
                proc.communicate(timeout=2.0)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception:  # noqa: BLE001 - closing a vanished device may fail in many ways
                pass
            self._ser = None
            self._fd = None


def make_transport(tc: TransportConfig):
    """Transport object for a :class:`TransportConfig`."""
    if tc.kind == "udp":
        return UdpListener(tc.udp_host, tc.udp_port, tc.recv_buffer_bytes)
    if tc.kind == "tcp":
        return TcpClient(tc.tcp_host, tc.tcp_port, tc.connect_timeout_s, tc.idle_reconnect_s, tc.max_read_bytes)
    if tc.kind == "serial":
        return SerialPort(
            tc.serial_port,
            tc.baudrate,
            tc.poll_interval_s,
            tc.max_read_bytes,
            tc.serial_reader,
            reader_nice=tc.serial_reader_nice,
        )
    raise TransportError(f"unknown transport kind {tc.kind!r}")
