"""Transports: back-off, serial via pyserial (loop://, socket://, a pty), TCP client, UDP listener."""

import os
import socket
import threading
import time

import pytest

from dmp_recognition.mocap.config import ReconnectConfig, TransportConfig
from dmp_recognition.mocap.errors import TransportError
from dmp_recognition.mocap.framing import AsciiLineFraming
from dmp_recognition.mocap.transports import Backoff, SerialPort, TcpClient, UdpListener, make_transport


def test_backoff_is_exponential_and_capped():
    b = Backoff.from_config(ReconnectConfig(initial_s=0.05, max_s=0.5, factor=2.0))
    assert [b.next_delay() for _ in range(7)] == pytest.approx([0.05, 0.1, 0.2, 0.4, 0.5, 0.5, 0.5])
    b.reset()
    assert b.next_delay() == 0.05
    with pytest.raises(ValueError):
        Backoff(1.0, 0.5)


def read_all(t, timeout_s=1.0, want=None):
    data, end = b"", time.monotonic() + timeout_s
    while time.monotonic() < end and (want is None or len(data) < want):
        chunk = t.read(0.05)
        if chunk:
            data += chunk
    return data


def test_serial_loop_url_carries_ascii_lines():
    port = SerialPort("loop://", baudrate=115200)
    port.open()
    line = AsciiLineFraming().encode(1.5, [1], [1], [[1.0, 2.0, 3.0]])
    port.write(line * 3)
    data = read_all(port, want=3 * len(line))
    frames = AsciiLineFraming().feed(data)
    assert [f.device_time for f in frames] == [1.5] * 3
    assert port.read(0.05) is None
    port.close()
    with pytest.raises(TransportError):
        port.read(0.01)


def test_serial_socket_url_and_loss():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = SerialPort(f"socket://127.0.0.1:{server.getsockname()[1]}")
    port.open()
    conn, _ = server.accept()
    conn.sendall(b"1.0 Channel1 1 2 3\n")
    assert read_all(port, want=19) == b"1.0 Channel1 1 2 3\n"
    conn.close()
    with pytest.raises(TransportError):
        for _ in range(20):
            port.read(0.05)
    port.close()
    server.close()


def test_serial_pty_device_and_disappearance():
    master, slave = os.openpty()
    import tty

    tty.setraw(slave)
    port = SerialPort(os.ttyname(slave), baudrate=115200)
    port.open()
    assert port._fd is not None  # a real device: select on its descriptor
    os.write(master, b"2.0 Channel1 4 5 6\n")
    assert read_all(port, want=19) == b"2.0 Channel1 4 5 6\n"
    os.close(master)
    os.close(slave)
    with pytest.raises(TransportError):
        for _ in range(20):
            port.read(0.05)
    port.close()


def test_serial_missing_device_is_a_transport_error():
    with pytest.raises(TransportError, match="cannot open serial port"):
        SerialPort("/dev/does-not-exist-vz4000").open()


def test_tcp_client_connect_read_close():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    c = TcpClient("127.0.0.1", port, connect_timeout_s=0.5, idle_reconnect_s=None)
    c.open()
    conn, _ = server.accept()
    conn.sendall(b"abc")
    assert read_all(c, want=3) == b"abc"
    assert c.read(0.02) is None
    conn.close()
    with pytest.raises(TransportError, match="closed the connection"):
        read_all(c)
    server.close()
    with pytest.raises(TransportError, match="cannot connect"):
        c.open()


def test_tcp_idle_connection_is_reopened():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    c = TcpClient("127.0.0.1", server.getsockname()[1], idle_reconnect_s=0.2)
    c.open()
    t0 = time.monotonic()
    with pytest.raises(TransportError, match="no data"):
        while True:
            c.read(0.05)
    assert 0.15 < time.monotonic() - t0 < 3.0  # the idle timeout, not a hang
    c.close()
    server.close()


def test_udp_listener_free_port_and_datagrams():
    u = UdpListener("127.0.0.1", 0)
    u.open()
    assert u.port and u.describe().endswith(str(u.port))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"x" * 48, ("127.0.0.1", u.port))
        s.sendto(b"y" * 8, ("127.0.0.1", u.port))
    assert read_all(u, want=1) == b"x" * 48  # one datagram per read
    assert u.read(0.5) == b"y" * 8
    assert u.read(0.02) is None
    busy = UdpListener("127.0.0.1", u.port)
    busy_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a socket without SO_REUSEADDR holds the port
    u.close()
    busy_sock.bind(("127.0.0.1", u.port))
    with pytest.raises(TransportError, match="cannot listen"):
        busy.open()
    busy_sock.close()


def test_make_transport_kinds():
    assert isinstance(make_transport(TransportConfig(kind="udp")), UdpListener)
    assert isinstance(make_transport(TransportConfig(kind="tcp")), TcpClient)
    assert isinstance(make_transport(TransportConfig(kind="serial", serial_port="loop://")), SerialPort)


def test_reads_are_bounded():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    c = TcpClient("127.0.0.1", server.getsockname()[1], max_read_bytes=1000, idle_reconnect_s=None)
    c.open()
    conn, _ = server.accept()
    sender = threading.Thread(target=conn.sendall, args=(b"z" * 100_000,))
    sender.start()
    sizes = []
    while sum(sizes) < 100_000:
        d = c.read(0.5)
        if d:
            sizes.append(len(d))
    sender.join()
    assert max(sizes) <= 1000
    conn.close()
    c.close()
    server.close()


@pytest.mark.parametrize("reader", SerialPort.READERS)
def test_serial_path_repointed_to_another_device_is_a_lost_line(tmp_path, reader):
    import tty

    a_master, a_slave = os.openpty()
    b_master, b_slave = os.openpty()
    tty.setraw(a_slave)
    link = tmp_path / "vz4000"
    link.symlink_to(os.ttyname(a_slave))
    port = SerialPort(str(link), reader=reader, reader_nice=0)
    try:
        port.open()
        os.write(a_master, b"2.0 Channel1 4 5 6\n")
        assert read_all(port, want=19) == b"2.0 Channel1 4 5 6\n"
        tmp = tmp_path / "tmp"
        tmp.symlink_to(os.ttyname(b_slave))
        os.replace(tmp, link)  # the line came back under another name; the old one still exists
        with pytest.raises(TransportError, match="now names another device"):
            deadline = time.monotonic() + 5.0  # the old device keeps sending: the path is what changed
            while time.monotonic() < deadline:
                os.write(a_master, b"2.1 Channel1 4 5 6\n")
                port.read(0.05)
                time.sleep(0.01)
    finally:
        port.close()
        for fd in (a_master, a_slave, b_master, b_slave):
            os.close(fd)


def test_serial_missing_device_fails_before_starting_a_reader(monkeypatch):
    import subprocess

    def no_reader(*a, **k):
        raise AssertionError("a reader process was started for a missing device")

    monkeypatch.setattr(subprocess, "Popen", no_reader)
    with pytest.raises(TransportError, match="No such file"):
        SerialPort("/dev/does-not-exist-vz4000", reader="process").open()


@pytest.mark.parametrize("reader", SerialPort.READERS)
def test_serial_bytes_received_before_the_path_moved_are_handed_over_first(tmp_path, reader):
    import tty

    a_master, a_slave = os.openpty()
    b_master, b_slave = os.openpty()
    tty.setraw(a_slave)
    link = tmp_path / "vz4000"
    link.symlink_to(os.ttyname(a_slave))
    port = SerialPort(str(link), reader=reader, reader_nice=0)
    try:
        port.open()
        os.write(a_master, b"2.0 Channel1 4 5 6\n")
        assert read_all(port, want=19) == b"2.0 Channel1 4 5 6\n"
        os.write(a_master, b"2.1 Channel1 4 5 6\n")
        time.sleep(0.3)  # the line is in (the reader process, then the pipe or) the tty buffer
        tmp = tmp_path / "tmp"
        tmp.symlink_to(os.ttyname(b_slave))
        os.replace(tmp, link)
        assert port.read(0.05) == b"2.1 Channel1 4 5 6\n"
        with pytest.raises(TransportError, match="now names another device"):
            port.read(0.05)
    finally:
        port.close()
        for fd in (a_master, a_slave, b_master, b_slave):
            os.close(fd)
