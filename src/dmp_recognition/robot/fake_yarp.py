"""Fake YARP peers that follow the documented text protocol: a name server and the iCub ports the YARP backend
talks to. First-class code: used by the tests and the benchmark, and usable by hand::

    python -m dmp_recognition.robot.fake_yarp --robot /icubSim     # prints the name server address

then ``yarp.name_server: {host: 127.0.0.1, port: <printed port>}`` (or a yarp.conf with that line) makes the
controller node drive the fake robot. Every server binds 127.0.0.1 on a free port (port 0).

Replies imitate YARP 3.12 controlboards: ``[is] <vocab> <values> [tsta] <seq> <time> [ok]`` (the stamp can be
turned off), ``[ok]`` for set commands, ``[fail]`` for bad indices / unknown get vocabs, ``[nak]`` for unparseable
or non-classic commands. Fault injection per port: ``fail_next``, ``reply_delay``, ``silent``, ``close_next``,
``classic = False`` (a YARP 4 style port that answers ``[nak]`` to the classic vocabulary).
"""

from __future__ import annotations

import argparse
import socket
import threading
import time

import numpy as np

from dmp_recognition.robot.bottle import YarpProtocolError, format_float, parse_bottle
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, FACE_EMOTIONS, FACE_PARTS

HOST = "127.0.0.1"


class _LineServer:
    """Threaded TCP server on 127.0.0.1 (port 0 = free port) handing each connection to :meth:`serve`."""

    def __init__(self, name: str, host: str = HOST, port: int = 0):
        self.name = name
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind((host, port))
        self._srv.listen(16)
        self.host, self.port = self._srv.getsockname()
        self._lock = threading.Lock()
        self._clients: list = []
        self._threads: list = []
        self._closed = False
        self.lines: list = []  # every line received, in order
        self.line_times: list = []  # time.perf_counter() when each line was read
        self.connections = 0
        self._accept_thread = threading.Thread(target=self._accept, name=f"fake-yarp {name}", daemon=True)
        self._accept_thread.start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                c, _ = self._srv.accept()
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

    def close(self) -> None:
        """Stop listening and close every connection."""
        self._closed = True
        try:
            self._srv.close()
        except OSError:
            pass
        self.drop_connections()


class FakeYarpNameServer(_LineServer):
    """Name server answering ``CONNECT`` + ``d`` + ``query <port>`` and the legacy ``NAME_SERVER query <port>``."""

    def __init__(self, host: str = HOST, port: int = 0):
        super().__init__("/root", host, port)
        self.registry: dict = {}

    def register(self, name: str, host: str, port: int, carrier: str = "tcp") -> None:
        """Register (or replace) a port."""
        with self._lock:
            self.registry[name] = (host, int(port), carrier)

    def unregister(self, name: str) -> None:
        """Forget a port."""
        with self._lock:
            self.registry.pop(name, None)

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
            self._answer(c, first[len("NAME_SERVER "):])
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
    """

    def __init__(self, name: str, host: str = HOST, port: int = 0):
        super().__init__(name, host, port)
        self.received: list = []
        self.fail_next = 0
        self.reply_delay = 0.0
        self.silent = False
        self.close_next = False
        self.clients: list = []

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
        self._send(c, f"Welcome {client}")
        while True:
            line = self._readline(f)
            if line is None or line == "q":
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
    """

    def __init__(self, name: str, limits, home=None, stamp: bool = True, classic: bool = True):
        super().__init__(name)
        self.lo = np.array([a for a, _ in limits], dtype=float)
        self.hi = np.array([b for _, b in limits], dtype=float)
        self.n = len(self.lo)
        self._pos = np.clip(np.zeros(self.n) if home is None else np.asarray(home, float), self.lo, self.hi)
        self._target = self._pos.copy()
        self._speed = np.full(self.n, 10.0)
        self._t = time.monotonic()
        self.modes = ["pos"] * self.n
        self.stamp = stamp
        self.classic = classic
        self._seq = 0
        self.stops = 0

    def _update(self) -> None:
        now = time.monotonic()
        dt, self._t = now - self._t, now
        d = self._target - self._pos
        step = self._speed * dt
        self._pos = np.where(np.abs(d) <= step, self._target, self._pos + np.sign(d) * step)

    def positions(self) -> np.ndarray:
        """Current joint positions, degrees."""
        with self._lock:
            self._update()
            return self._pos.copy()

    def _is(self, body: str) -> str:
        self._seq += 1
        st = f" [tsta] {self._seq} {time.time():.3f}" if self.stamp else ""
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
            return self._is(f"dons {int(np.allclose(self._pos, self._target))}")
        if what == "don":
            j = self._joint(b[2])
            return self._is(f"don {int(abs(self._pos[j] - self._target[j]) < 1e-9)}")
        if what == "llim":
            j = self._joint(b[2])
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
        if what == "poss":
            if any(m != "pos" for m in self.modes):
                return "[fail]"
            self._target = np.clip(self._values(b[2]), self.lo, self.hi)
        elif what == "pos":
            j = self._joint(b[2])
            self._target[j] = float(np.clip(float(b[3]), self.lo[j], self.hi[j]))
        elif what == "vels":
            self._speed = np.abs(self._values(b[2]))
        elif what == "vel":
            self._speed[self._joint(b[2])] = abs(float(b[3]))
        elif what in ("accs", "acc"):
            pass
        elif what == "stos":
            self._target = self._pos.copy()
            self.stops += 1
        elif what == "sto":
            j = self._joint(b[2])
            self._target[j] = self._pos[j]
        elif what == "icmd" and b[2] == "cmod":
            j = self._joint(b[3])
            if str(b[4]) not in ("idl", "pos", "posd", "vel", "torq"):
                raise ValueError(b[4])
            self.modes[j] = str(b[4])
        else:
            raise ValueError(what)
        return "[ok]"


class FakeEmotionInterface(FakeTextPort):
    """emotionInterface: ``set <leb|reb|mou|eli|all> <emotion>`` and ``set raw <code>`` -> ``[ok]``/``[fail]``."""

    def __init__(self, name: str):
        super().__init__(name)
        self.state = {"leb": "neu", "reb": "neu", "mou": "neu", "eli": "neu"}
        self.raw: list = []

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
    """Raw face port (``/icub/face/raw/in``): consumes ``do`` strings, never replies."""

    def handle_rpc(self, text: str) -> None:
        return None


class FakeGazeController(FakeTextPort):
    """iKinGazeCtrl stand-in: ``do x y z`` streamed fixation points, RPC ``look 3D (x y z)`` -> ``[ack]``."""

    def __init__(self, name: str):
        super().__init__(name)
        self.points: list = []

    def handle_stream(self, text: str) -> None:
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
    """

    def __init__(self, robot: str = "/icub", gaze: bool = True, blinker: bool = True, stamp: bool = True,
                 home: dict | None = None):
        home = home or {}
        self.robot = robot
        self.name_server = FakeYarpNameServer()
        self.head = FakeControlBoard(f"{robot}/head/rpc:i", DEFAULT_LIMITS_DEG["head"], home.get("head"), stamp)
        self.right_arm = FakeControlBoard(f"{robot}/right_arm/rpc:i", DEFAULT_LIMITS_DEG["right_arm"],
                                          home.get("right_arm"), stamp)
        self.emotions = FakeEmotionInterface(f"{robot}/face/emotions/in")
        self.face_raw = FakeRawFacePort(f"{robot}/face/raw/in")
        self.ports = [self.head, self.right_arm, self.emotions, self.face_raw]
        self.gaze_stream = self.gaze_rpc = self.blinker = None
        if gaze:
            self.gaze_stream = FakeGazeController("/iKinGazeCtrl/xd:i")
            self.gaze_rpc = FakeGazeController("/iKinGazeCtrl/rpc")
            self.ports += [self.gaze_stream, self.gaze_rpc]
        if blinker:
            self.blinker = FakeBlinker("/iCubBlinker/rpc")
            self.ports.append(self.blinker)
        for p in self.ports:
            self.name_server.register(p.name, p.host, p.port)

    def yarp_config(self, **overrides) -> dict:
        """``yarp:`` section of config/icub.yaml pointing at this fake robot (overrides merged on top)."""
        cfg = {"robot": self.robot, "name_server": {"host": self.name_server.host, "port": self.name_server.port},
               "timeout": 0.5, "connect_timeout": 0.5, "reconnect_attempts": 1, "reconnect_backoff": 0.05,
               "ports": {"head": "{robot}/head/rpc:i", "right_arm": "{robot}/right_arm/rpc:i",
                         "emotions": "{robot}/face/emotions/in", "face_raw": "", "gaze": "", "blinker": ""}}
        for k, v in overrides.items():
            if isinstance(v, dict) and isinstance(cfg.get(k), dict):
                cfg[k] = {**cfg[k], **v}
            else:
                cfg[k] = v
        return cfg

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
    args = ap.parse_args(argv)
    fake = FakeICub(args.robot, not args.no_gaze, not args.no_blinker, not args.no_stamp)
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
