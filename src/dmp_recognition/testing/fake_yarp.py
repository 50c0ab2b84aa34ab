"""Fake YARP peers that behave like YARP 3.12 on the wire: a name server and the iCub ports the YARP backend talks
to. First-class code: used by the tests and the benchmark, and usable by hand::

    python -m dmp_recognition.testing.fake_yarp --robot /icubSim     # prints the name server address

then ``yarp.name_server: {host: 127.0.0.1, port: <printed port>}`` (or a yarp.conf with that line) makes the
controller node drive the fake robot. Every server binds 127.0.0.1 on a free port (port 0).

What it does like real YARP (by default):

- one connection per sender name: a second ``CONNECT <name>`` with a name already connected to a port closes the
  older socket at once;
- ports with a replier (controlboards, emotionInterface, gaze rpc, blinker) answer ``do`` exactly like ``d``;
  plain readers (raw face port, gaze ``xd:i`` stream) answer neither;
- replies ``[is] <vocab> <values> [tsta] <seq> <time> [ok]`` (seq from 0, time with ~20 digits), ``[ok]`` for
  ``set``, ``[fail]`` for a bad joint index on ``set`` / unknown ``get`` vocab, ``[nak]`` for unknown commands;
  with ``CONNACK`` every reply is followed by ``<ACK>``, a plain reader answers each message with ``<ACK>`` alone,
  and ``q`` is answered by ``<ACK>`` before closing;
- the name server registers itself as ``/root``;
- ``set icmd cmod <j> <vocab>`` takes any vocab (``[ok]``) and keeps its first 4 characters (``bogus`` -> ``bogu``);
- no limits and no ramp: targets are applied unclipped and at once; ``set poss`` answers ``[ok]`` in any control
  mode (joints not in position mode do not move); ``get llim`` does not check the joint index;
- ``dons_always_zero``: ``get dons`` / ``get don`` stay 0 forever (fakeMotionControl);
- a face port served by a plain reader never answers (``FakeEmotionInterface(replies=False)``);
- :meth:`FakeYarpNameServer.restart` forgets every registration (ports must register again).

Options beyond real YARP: ``ramp=True`` moves joints at their reference speeds (a physical robot does), fault
injection per port (``fail_next``, ``reply_delay``, ``silent``, ``close_next``, ``classic = False`` for a YARP 4
style port answering ``[nak]`` to the classic vocabulary). Not modelled: carriers other than text (tcp/fast_tcp
binary bottles, udp, mcast), port registration by clients, ``state:o`` streaming, real controlboard dynamics
(acceleration, tracking error, interaction/compliance modes), per-joint ``posd``/``vel`` control, and a LAN
address in registrations. Position commands take effect at the device's next 20 ms update (``update_period``), so
an encoder read right after one shows the old position, as on YARP 3.12.
"""

from __future__ import annotations

import argparse
import math
import socket
import threading
import time
from typing import Any

import numpy as np

from dmp_recognition.robot.bottle import YarpProtocolError, format_float, parse_bottle
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, FACE_EMOTIONS, FACE_PARTS

HOST = "127.0.0.1"


class _LineServer:
    """Threaded TCP server on 127.0.0.1 (port 0 = free port) handing each connection to :meth:`serve`."""

    def __init__(self, name: str, host: str = HOST, port: int = 0):
        self.name = name
        self._lock = threading.RLock()
        self._listen(host, port)
        self._clients: list = []
        self._threads: list = []
        self._closed = False
        self.lines: list = []  # every line received, in order
        self.line_times: list = []  # time.perf_counter() when each line was read
        self.connections = 0
        self._start_accepting()

    def _listen(self, host: str, port: int) -> None:
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind((host, port))
        self._srv.listen(16)
        self.host, self.port = self._srv.getsockname()

    def _start_accepting(self) -> None:
        self._accept_thread = threading.Thread(
            target=self._accept, args=(self._srv,), name=f"fake-yarp {self.name}", daemon=True
        )
        self._accept_thread.start()

    def _accept(self, srv: socket.socket) -> None:
        while not self._closed:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            with self._lock:
                self._clients.append(c)
                self.connections += 1
            t = threading.Thread(target=self._run, args=(c,), daemon=True)
            self._threads.append(t)
            t.start()

    def _run(self, c: socket.socket) -> None:
        f = c.makefile("rb")
        try:
            self.serve(c, f)
        except (OSError, ValueError):
            pass
        finally:
            with self._lock:
                if c in self._clients:
                    self._clients.remove(c)
            try:
                f.close()
                c.close()
            except OSError:
                pass

    def _readline(self, f) -> str | None:
        b = f.readline()
        if not b:
            return None
        line = b.decode("utf-8", errors="replace").rstrip("\r\n")
        with self._lock:
            self.lines.append(line)
            self.line_times.append(time.perf_counter())
        return line

    @staticmethod
    def _send(c: socket.socket, *lines: str) -> None:
        c.sendall("".join(line + "\r\n" for line in lines).encode("utf-8"))

    def serve(self, c: socket.socket, f) -> None:
        """Handle one connection (subclasses)."""
        raise NotImplementedError

    def drop_connections(self) -> None:
        """Close every open client connection (the server keeps listening)."""
        with self._lock:
            for c in self._clients:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                    c.close()
                except OSError:
                    pass
            self._clients.clear()

    def _close_listener(self) -> None:
        try:
            self._srv.shutdown(socket.SHUT_RDWR)  # wakes the accept() of the server thread (Linux)
        except OSError:
            pass
        try:
            self._srv.close()
        except OSError:
            pass
        self._accept_thread.join(timeout=2.0)

    def close(self) -> None:
        """Stop listening and close every connection."""
        self._closed = True
        self._close_listener()
        self.drop_connections()


class FakeYarpNameServer(_LineServer):
    """Name server answering ``CONNECT`` + ``d`` + ``query <port>`` and the legacy ``NAME_SERVER query <port>``."""

    def __init__(self, host: str = HOST, port: int = 0):
        super().__init__("/root", host, port)
        self.registry: dict = {}
        self._register_self()

    def _register_self(self) -> None:
        """yarpserver registers itself as ``/root`` (it answers ``query /root`` with its own address)."""
        self.register("/root", self.host, self.port)

    def register(self, name: str, host: str, port: int, carrier: str = "tcp") -> None:
        """Register (or replace) a port."""
        with self._lock:
            self.registry[name] = (host, int(port), carrier)

    def unregister(self, name: str) -> None:
        """Forget a port."""
        with self._lock:
            self.registry.pop(name, None)

    def stop(self) -> None:
        """Go down like a killed yarpserver: stop listening, drop every connection, forget every registration."""
        with self._lock:
            self.registry.clear()
        self._close_listener()
        self.drop_connections()

    def start(self) -> None:
        """Come back on the same address with an empty registry (ports must register again)."""
        self._listen(self.host, self.port)
        self._register_self()
        self._start_accepting()

    def restart(self) -> None:
        """:meth:`stop` then :meth:`start`: every registration is lost."""
        self.stop()
        self.start()

    def _answer(self, c, query: str) -> None:
        w = query.split()
        lines = []
        if len(w) == 2 and w[0] == "query":
            with self._lock:
                reg = self.registry.get(w[1])
            if reg is not None:
                lines.append(f"registration name {w[1]} ip {reg[0]} port {reg[1]} type {reg[2]}")
        self._send(c, *lines, "*** end of message")

    def serve(self, c, f) -> None:
        first = self._readline(f)
        if first is None:
            return
        if first.startswith("NAME_SERVER "):
            self._answer(c, first[len("NAME_SERVER ") :])
            return
        if not first.startswith(("CONNECT ", "CONNACK ")):
            return
        self._send(c, "Welcome " + first.split(" ", 1)[1])
        while True:
            line = self._readline(f)
            if line is None or line == "q":
                return
            if line in ("d", "do"):
                body = self._readline(f)
                if body is None:
                    return
                self._answer(c, body)


class FakeTextPort(_LineServer):
    """A YARP port over the text carrier. Subclasses implement :meth:`handle_rpc` / :meth:`handle_stream`.

    Attributes
    ----------
    received : list of (str, str)
        (``"d"`` or ``"do"``, bottle text) of every message, in order.
    fail_next : int
        Answer ``[fail]`` to this many next RPCs.
    reply_delay : float
        Seconds to wait before each reply.
    silent : bool
        Never reply to ``d`` (like a plain reader port).
    close_next : bool
        Close the connection on the next message, without reply.
    replier : bool
        True (class default) for ports served by a replier: ``d`` and ``do`` are both answered. False for plain
        readers, which answer neither.
    clients : list of str
        Sender names in the order they connected.
    takeovers : int
        Connections closed because a newer one used the same sender name.
    """

    replier = True

    def __init__(self, name: str, host: str = HOST, port: int = 0):
        super().__init__(name, host, port)
        self.received: list = []
        self.fail_next = 0
        self.reply_delay = 0.0
        self.silent = False
        self.close_next = False
        self.clients: list = []
        self.takeovers = 0
        self._by_name: dict = {}

    def handle_rpc(self, text: str) -> str | None:
        """Reply line to an RPC (None: no reply)."""
        return "[fail]"

    def handle_stream(self, text: str) -> None:
        """Consume a streamed bottle."""

    def serve(self, c, f) -> None:
        first = self._readline(f)
        if first is None or not first.startswith(("CONNECT ", "CONNACK ")):
            return
        ack = first.startswith("CONNACK")
        client = first.split(" ", 1)[1] if " " in first else ""
        with self._lock:
            self.clients.append(client)
            older = self._by_name.get(client)
            self._by_name[client] = c
        if older is not None:  # YARP: one connection per sender name, the older one is closed at once
            with self._lock:
                self.takeovers += 1
            try:
                older.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._send(c, f"Welcome {client}")
        try:
            self._serve_messages(c, f, ack)
        finally:
            with self._lock:
                if self._by_name.get(client) is c:
                    del self._by_name[client]

    def _serve_messages(self, c, f, ack: bool) -> None:
        while True:
            line = self._readline(f)
            if line is None:
                return
            if line == "q":
                if ack:
                    self._send(c, "<ACK>")
                return
            if line not in ("d", "do"):
                continue
            body = self._readline(f)
            if body is None:
                return
            with self._lock:
                self.received.append((line, body))
                close = self.close_next
                self.close_next = False
            if close:
                c.shutdown(socket.SHUT_RDWR)
                return
            if line == "do":
                self.handle_stream(body)
            if not self.replier:  # a plain reader answers nothing; under CONNACK it still acknowledges
                if ack:
                    self._send(c, "<ACK>")
                continue
            if self.reply_delay > 0:
                time.sleep(self.reply_delay)
            with self._lock:
                failing = self.fail_next > 0
                self.fail_next -= 1 if failing else 0
            reply = "[fail]" if failing else self.handle_rpc(body)
            if reply is not None and not self.silent:
                self._send(c, reply, *(["<ACK>"] if ack else []))

    def texts(self, kind: str | None = None) -> list:
        """Bottle texts received (optionally only ``d`` or ``do`` ones)."""
        with self._lock:
            return [t for k, t in self.received if kind is None or k == kind]


def _fmt(x: float) -> str:
    return format_float(float(x))


class FakeControlBoard(FakeTextPort):
    """Controlboard RPC with joints that move at their reference speeds (wall clock).

    Parameters
    ----------
    name : str
        Port name (``/icub/head/rpc:i``).
    limits : sequence of (lo, hi)
        Position limits per joint, degrees (the number of joints is their count).
    home : sequence of float, optional
        Start positions, degrees.
    stamp : bool, optional (default: True)
        Add the ``[tsta] <seq> <time>`` envelope to get replies (YARP >= 3).
    classic : bool, optional (default: True)
        False: answer ``[nak]`` to every command (YARP 4 moved this vocabulary).
    ramp : bool, optional (default: False)
        False (fakeMotionControl): targets are reached at once. True: joints move at their reference speeds.
    dons_always_zero : bool, optional (default: False)
        ``get dons`` / ``get don`` answer 0 forever (fakeMotionControl never reports done).
    update_period : float, optional (default: 0.02)
        Seconds between the device thread's updates: a position command (``set pos``/``poss``/``sto``/``stos``)
        takes effect at the next update, so an encoder read right after it still shows the old position (as
        fakeMotionControl behind controlBoard_nws_yarp does). 0: at once.
    """

    def __init__(
        self,
        name: str,
        limits,
        home=None,
        stamp: bool = True,
        classic: bool = True,
        ramp: bool = False,
        dons_always_zero: bool = False,
        update_period: float = 0.02,
    ):
        super().__init__(name)
        self.lo = np.array([a for a, _ in limits], dtype=float)
        self.hi = np.array([b for _, b in limits], dtype=float)
        self.n = len(self.lo)
        self.ramp = ramp
        self.dons_always_zero = dons_always_zero
        self._pos = np.zeros(self.n) if home is None else np.asarray(home, float).copy()
        self._target = self._pos.copy()
        self._speed = np.full(self.n, 10.0)
        self._t = time.monotonic()
        self.modes = ["pos"] * self.n
        self.stamp = stamp
        self.classic = classic
        self._seq = 0
        self.stops = 0
        self.stop_times: list = []  # time.perf_counter() of every set stos / set sto
        self.max_abs_target = 0.0  # largest |target| ever commanded, degrees (unclipped, like the device)
        self.update_period = float(update_period)
        self._pending: list = []  # (monotonic time it takes effect, function applying it) of position commands

    def _advance(self, t: float) -> None:
        """Move the joints from the last update to time ``t`` (monotonic s)."""
        dt, self._t = t - self._t, t
        if not self.ramp:
            self._pos = self._target.copy()
            return
        d = self._target - self._pos
        step = self._speed * dt
        self._pos = np.where(np.abs(d) <= step, self._target, self._pos + np.sign(d) * step)

    def _update(self) -> None:
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now:
            t_apply, apply = self._pending.pop(0)
            self._advance(max(t_apply, self._t))
            apply()
        self._advance(now)

    def _command(self, apply) -> None:
        """Apply a position command at the device's next update (at once with ``update_period`` 0)."""
        if self.update_period <= 0:
            apply()
            return
        now = time.monotonic()
        self._pending.append(((math.floor(now / self.update_period) + 1) * self.update_period, apply))

    def positions(self) -> np.ndarray:
        """Current joint positions, degrees."""
        with self._lock:
            self._update()
            return self._pos.copy()

    def _is(self, body: str) -> str:
        st = f" [tsta] {self._seq} {time.time():.11f}" if self.stamp else ""
        self._seq += 1
        return f"[is] {body}{st} [ok]"

    def handle_rpc(self, text: str) -> str:
        try:
            b = parse_bottle(text)
        except YarpProtocolError:
            return "[nak]"
        if not self.classic or not b or not isinstance(b[0], str) or b[0] not in ("get", "set"):
            return "[nak]"
        with self._lock:
            self._update()
            try:
                return self._get(b) if b[0] == "get" else self._set(b)
            except (IndexError, TypeError, ValueError):
                return "[fail]"

    def _joint(self, v) -> int:
        if not isinstance(v, int) or not 0 <= v < self.n:
            raise IndexError(v)
        return v

    def _get(self, b) -> str:
        what = b[1]
        if what == "axes":
            return self._is(f"axes {self.n}")
        if what == "encs":
            return self._is("encs (" + " ".join(_fmt(x) for x in self._pos) + ")")
        if what == "enc":
            return self._is(f"enc {_fmt(self._pos[self._joint(b[2])])}")
        if what == "dons":
            return self._is(f"dons {int(not self.dons_always_zero and np.allclose(self._pos, self._target))}")
        if what == "don":
            j = self._joint(b[2])
            done = not self.dons_always_zero and abs(self._pos[j] - self._target[j]) < 1e-9
            return self._is(f"don {int(done)}")
        if what == "llim":  # no index check (YARP 3.12): another joint's limits for an index out of range
            j = int(b[2]) % self.n
            return self._is(f"llim {_fmt(self.lo[j])} {_fmt(self.hi[j])}")
        if what == "icmd" and b[2] == "cmod":
            j = self._joint(b[3])
            return self._is(f"{j} [{self.modes[j]}]")
        if what == "icmd" and b[2] == "cmds":
            return self._is("[cmds] (" + " ".join(f"[{m}]" for m in self.modes) + ")")
        raise ValueError(what)

    def _values(self, lst) -> np.ndarray:
        if not isinstance(lst, list) or len(lst) != self.n:
            raise ValueError("list size")
        return np.array([float(v) for v in lst])

    def _set(self, b) -> str:
        what = b[1]
        if what == "poss":  # [ok] in any mode; joints not in position mode do not move; no clipping
            v = self._values(b[2])
            inpos = np.array([m == "pos" for m in self.modes])

            def poss():
                self._target = np.where(inpos, v, self._target)

            self._command(poss)
            self.max_abs_target = max(self.max_abs_target, float(np.max(np.abs(v))))
        elif what == "pos":
            j = self._joint(b[2])
            if self.modes[j] == "pos":
                value = float(b[3])

                def pos():
                    self._target[j] = value

                self._command(pos)
                self.max_abs_target = max(self.max_abs_target, abs(value))
        elif what == "vels":
            self._speed = np.abs(self._values(b[2]))
        elif what == "vel":
            self._speed[self._joint(b[2])] = abs(float(b[3]))
        elif what in ("accs", "acc"):
            pass
        elif what == "stos":

            def stos():
                self._target = self._pos.copy()

            self._command(stos)
            self.stops += 1
            self.stop_times.append(time.perf_counter())
        elif what == "sto":
            j = self._joint(b[2])

            def sto():
                self._target[j] = self._pos[j]

            self._command(sto)
            self.stop_times.append(time.perf_counter())
        elif what == "icmd" and b[2] == "cmod":  # any vocab is taken ([ok]) and kept as 4 characters
            j = self._joint(b[3])
            self.modes[j] = str(b[4])[:4]
        else:
            raise ValueError(what)
        return "[ok]"


class FakeEmotionInterface(FakeTextPort):
    """emotionInterface: ``set <leb|reb|mou|eli|all> <emotion>`` and ``set raw <code>`` -> ``[ok]``/``[fail]``.

    ``replies=False``: a face port served by a plain reader (``yarp read``, common with the simulator): the
    commands are consumed (and applied to :attr:`state`) but never answered.
    """

    def __init__(self, name: str, replies: bool = True):
        super().__init__(name)
        self.state = {"leb": "neu", "reb": "neu", "mou": "neu", "eli": "neu"}
        self.raw: list = []
        self.replier = replies

    def handle_stream(self, text: str) -> None:
        if not self.replier:
            self.handle_rpc(text)

    def handle_rpc(self, text: str) -> str:
        try:
            b = [str(x) for x in parse_bottle(text)]
        except YarpProtocolError:
            return "[nak]"
        if len(b) == 3 and b[0] == "set" and b[1] == "raw" and len(b[2]) == 3 and b[2][0] in "LRMS":
            with self._lock:
                self.raw.append(b[2])
            return "[ok]"
        if len(b) == 3 and b[0] == "set" and b[1] in FACE_PARTS and b[2] in FACE_EMOTIONS:
            with self._lock:
                for p in ("leb", "reb", "mou", "eli") if b[1] == "all" else (b[1],):
                    self.state[p] = b[2]
            return "[ok]"
        return "[fail]"


class FakeRawFacePort(FakeTextPort):
    """Raw face port (``/icub/face/raw/in``): a plain reader, consumes strings, never replies."""

    replier = False

    def handle_rpc(self, text: str) -> None:
        return None


class FakeGazeController(FakeTextPort):
    """iKinGazeCtrl stand-in: ``x y z`` streamed to ``xd:i`` (a plain reader, no reply), RPC ``look 3D (x y z)`` on
    ``/iKinGazeCtrl/rpc`` -> ``[ack]``."""

    def __init__(self, name: str, stream: bool = False):
        super().__init__(name)
        self.points: list = []
        self.replier = not stream

    def handle_stream(self, text: str) -> None:
        if self.replier:
            self.handle_rpc(text)
            return
        try:
            v = parse_bottle(text)
            if len(v) == 3:
                with self._lock:
                    self.points.append(tuple(float(x) for x in v))
        except (YarpProtocolError, TypeError, ValueError):
            pass

    def handle_rpc(self, text: str) -> str:
        try:
            b = parse_bottle(text)
        except YarpProtocolError:
            return "[nack]"
        if len(b) == 3 and b[0] == "look" and str(b[1]) == "3D" and isinstance(b[2], list) and len(b[2]) == 3:
            with self._lock:
                self.points.append(tuple(float(x) for x in b[2]))
            return "[ack]"
        return "[nack]"


class FakeBlinker(FakeTextPort):
    """iCubBlinker rpc: ``start`` / ``stop`` -> ``[ok]``."""

    def __init__(self, name: str):
        super().__init__(name)
        self.running = True

    def handle_rpc(self, text: str) -> str:
        t = text.strip()
        if t in ("start", "stop"):
            with self._lock:
                self.running = t == "start"
            return "[ok]"
        return "[fail]"


def yarp_section(robot: str, host: str, port: int, /, **overrides) -> dict:
    """``yarp:`` section of config/icub.yaml for a test robot: prefix ``robot``, the name server at ``host``:``port``,
    short timeouts, the head, right arm and face ports, no gaze or blinker (``overrides`` merged on top, one level
    deep)."""
    cfg: dict[str, Any] = {
        "robot": robot,
        "name_server": {"host": host, "port": int(port)},
        "timeout": 1.0,
        "connect_timeout": 1.0,
        "reconnect_attempts": 1,
        "reconnect_backoff": 0.05,
        "ports": {
            "head": "{robot}/head/rpc:i",
            "right_arm": "{robot}/right_arm/rpc:i",
            "emotions": "{robot}/face/emotions/in",
            "face_raw": "",
            "gaze": "",
            "blinker": "",
        },
    }
    for k, v in overrides.items():
        cfg[k] = {**cfg[k], **v} if isinstance(v, dict) and isinstance(cfg.get(k), dict) else v
    return cfg


class FakeICub:
    """Name server plus the ports of one iCub (controlboards, face, gaze, blinker), all on 127.0.0.1.

    Parameters
    ----------
    robot : str (default: "/icub")
        Port prefix.
    gaze : bool (default: True)
        Also run ``/iKinGazeCtrl/xd:i`` and ``/iKinGazeCtrl/rpc``.
    blinker : bool (default: True)
        Also run ``/iCubBlinker/rpc``.
    stamp : bool (default: True)
        Controlboard replies carry the ``[tsta]`` envelope.
    home : dict, optional
        Start positions per part (degrees).
    ramp : bool (default: False)
        Joints move at their reference speeds (False: targets reached at once, like fakeMotionControl).
    dons_always_zero : bool (default: False)
        ``get dons`` answers 0 forever.
    face_replies : bool (default: True)
        False: the emotions port is a plain reader that never answers.
    """

    def __init__(
        self,
        robot: str = "/icub",
        gaze: bool = True,
        blinker: bool = True,
        stamp: bool = True,
        home: dict | None = None,
        ramp: bool = False,
        dons_always_zero: bool = False,
        face_replies: bool = True,
    ):
        home = home or {}
        self.robot = robot
        self.name_server = FakeYarpNameServer()
        self.head = FakeControlBoard(
            f"{robot}/head/rpc:i",
            DEFAULT_LIMITS_DEG["head"],
            home.get("head"),
            stamp,
            ramp=ramp,
            dons_always_zero=dons_always_zero,
        )
        self.right_arm = FakeControlBoard(
            f"{robot}/right_arm/rpc:i",
            DEFAULT_LIMITS_DEG["right_arm"],
            home.get("right_arm"),
            stamp,
            ramp=ramp,
            dons_always_zero=dons_always_zero,
        )
        self.emotions = FakeEmotionInterface(f"{robot}/face/emotions/in", replies=face_replies)
        self.face_raw = FakeRawFacePort(f"{robot}/face/raw/in")
        self.ports = [self.head, self.right_arm, self.emotions, self.face_raw]
        self.gaze_stream = self.gaze_rpc = self.blinker = None
        if gaze:
            self.gaze_stream = FakeGazeController("/iKinGazeCtrl/xd:i", stream=True)
            self.gaze_rpc = FakeGazeController("/iKinGazeCtrl/rpc")
            self.ports += [self.gaze_stream, self.gaze_rpc]
        if blinker:
            self.blinker = FakeBlinker("/iCubBlinker/rpc")
            self.ports.append(self.blinker)
        self.register_all()

    def register_all(self) -> None:
        """Register every port on the name server (what each module does at start-up)."""
        for p in self.ports:
            self.name_server.register(p.name, p.host, p.port)

    def restart_name_server(self, register: bool = True) -> None:
        """Restart the name server (every registration lost); ``register``: the modules register again."""
        self.name_server.restart()
        if register:
            self.register_all()

    @property
    def boards(self) -> list:
        """The controlboards."""
        return [self.head, self.right_arm]

    def yarp_config(self, **overrides) -> dict:
        """``yarp:`` section of config/icub.yaml pointing at this fake robot (overrides merged on top)."""
        return yarp_section(self.robot, self.name_server.host, self.name_server.port, **overrides)

    def close(self) -> None:
        """Stop every server."""
        for p in self.ports:
            p.close()
        self.name_server.close()

    def __enter__(self) -> FakeICub:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv=None) -> int:
    """Run a fake iCub until interrupted and print where its name server listens."""
    ap = argparse.ArgumentParser(description="Fake YARP name server + iCub ports (text protocol) on 127.0.0.1.")
    ap.add_argument("--robot", default="/icub", help="port prefix (default /icub; /icubSim for the simulator)")
    ap.add_argument("--no-gaze", action="store_true", help="do not run the iKinGazeCtrl ports")
    ap.add_argument("--no-blinker", action="store_true", help="do not run /iCubBlinker/rpc")
    ap.add_argument("--no-stamp", action="store_true", help="controlboard replies without [tsta] envelope")
    ap.add_argument("--ramp", action="store_true", help="joints move at their reference speeds (default: at once)")
    ap.add_argument("--dons-zero", action="store_true", help="get dons always answers 0")
    ap.add_argument("--silent-face", action="store_true", help="the emotions port never replies (plain reader)")
    args = ap.parse_args(argv)
    fake = FakeICub(
        args.robot,
        not args.no_gaze,
        not args.no_blinker,
        not args.no_stamp,
        ramp=args.ramp,
        dons_always_zero=args.dons_zero,
        face_replies=not args.silent_face,
    )
    ns = fake.name_server
    print(f"fake YARP name server at {ns.host} {ns.port}  (yarp.conf line: '{ns.host} {ns.port} yarp')", flush=True)
    for p in fake.ports:
        print(f"  {p.name:32s} {p.host}:{p.port}", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        fake.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
