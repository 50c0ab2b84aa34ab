"""YARP backend: controlboard RPC per part, face through emotionInterface, gaze through iKinGazeCtrl, all over
the text carrier (:mod:`dmp_recognition.robot.yarp_text`). Degrees toward YARP.

Controlboard (``/<robot>/<part>/rpc:i``): ``get axes``, ``get encs``, ``get dons``, ``get llim <j>``,
``get icmd cmod <j>`` / ``set icmd cmod <j> pos``, ``set vels (...)``, ``set poss (...)``, ``set stos``.
A move is the ctpService pattern: reference speeds, then ``set poss``; completion by ``get dons``.
Face (``/<robot>/face/emotions/in``): ``set leb sur``, ``set reb sur``, ``set raw S24`` (or the raw code alone with
``do`` to ``/<robot>/face/raw/in``). Gaze: three floats with ``do`` to ``/iKinGazeCtrl/xd:i``, or
``look 3D (x y z)`` to ``/iKinGazeCtrl/rpc`` (reply ``[ack]``). Blinker: ``stop`` / ``start`` to its rpc port.
"""

from __future__ import annotations

import threading

import numpy as np

from dmp_recognition.robot.backend import CommandLog, RobotBackend
from dmp_recognition.robot.bottle import Vocab, format_bottle, parse_reply
from dmp_recognition.robot.errors import (
    ControlModeError,
    RobotConfigError,
    UnsupportedCommand,
    YarpCommandFailed,
    YarpError,
    YarpNak,
    YarpProtocolError,
)
from dmp_recognition.robot.model import FaceState
from dmp_recognition.robot.yarp_text import NameServerClient, YarpPort, read_yarp_conf

V = Vocab


class ControlBoardClient:
    """Classic text RPC of a YARP controlboard (degrees).

    Parameters
    ----------
    port : YarpPort
        ``/<robot>/<part>/rpc:i``.
    stop_port : YarpPort, optional
        Second connection to the same port used only for ``set stos`` (a stop never waits behind a command).
    vocab_style : str, optional (default: "bare")
    """

    def __init__(self, port: YarpPort, stop_port: YarpPort | None = None, vocab_style: str = "bare"):
        self.port = port
        self.stop_port = stop_port or port
        self.vocab_style = vocab_style

    def _rpc(self, items, echo=(), read: bool = False, port: YarpPort | None = None):
        port = port or self.port
        text = format_bottle(items, self.vocab_style)
        line = port.rpc(text, retry=read)
        r = parse_reply(line, echo)
        if r.status == "nak":
            raise YarpNak(f"{port.name} answered [nak] to '{text}': it does not understand the classic "
                          f"controlboard text vocabulary (YARP 4 serves it elsewhere, e.g. <part>/nws/rpc:i? "
                          f"set yarp.ports)")
        if not r.ok:
            raise YarpCommandFailed(f"{port.name}: '{text}' answered {line!r}")
        return r

    def axes(self) -> int:
        """Number of joints (``get axes``)."""
        r = self._rpc([V("get"), V("axes")], ("axes",), read=True)
        try:
            return int(r.values[0])
        except (IndexError, TypeError, ValueError):
            raise YarpProtocolError(f"{self.port.name}: cannot read axes from {r.text!r}") from None

    def encoders(self) -> np.ndarray:
        """All encoders, degrees (``get encs``)."""
        r = self._rpc([V("get"), V("encs")], ("encs",), read=True)
        vals = r.values[0] if r.values and isinstance(r.values[0], list) else r.values
        try:
            return np.asarray([float(v) for v in vals])
        except (TypeError, ValueError):
            raise YarpProtocolError(f"{self.port.name}: cannot read encoders from {r.text!r}") from None

    def motion_done(self) -> bool:
        """True when every joint finished its move (``get dons``; one flag, or a list in old versions)."""
        r = self._rpc([V("get"), V("dons")], ("dons",), read=True)
        vals = r.values[0] if r.values and isinstance(r.values[0], list) else r.values
        if not vals:
            raise YarpProtocolError(f"{self.port.name}: no motion-done flag in {r.text!r}")
        return all(int(v) != 0 for v in vals)

    def limits(self, j: int) -> tuple:
        """(min, max) position limits of joint ``j``, degrees (``get llim j``)."""
        r = self._rpc([V("get"), V("llim"), int(j)], ("llim",), read=True)
        nums = [v for v in r.values if isinstance(v, (int, float))]
        if len(nums) == 3 and int(nums[0]) == j:   # some servers echo the joint index
            nums = nums[1:]
        if len(nums) != 2:
            raise YarpProtocolError(f"{self.port.name}: cannot read limits of joint {j} from {r.text!r}")
        return float(nums[0]), float(nums[1])

    def control_mode(self, j: int) -> str:
        """Control mode vocab of joint ``j`` (``get icmd cmod j`` -> ``[is] j pos``)."""
        r = self._rpc([V("get"), V("icmd"), V("cmod"), int(j)], ("icmd", "cmod"), read=True)
        words = [v for v in r.values if isinstance(v, str)]
        if not words:
            raise YarpProtocolError(f"{self.port.name}: cannot read the control mode of joint {j} from {r.text!r}")
        return str(words[-1])

    def set_control_mode(self, j: int, mode: str = "pos") -> None:
        """``set icmd cmod j <mode>``."""
        self._rpc([V("set"), V("icmd"), V("cmod"), int(j), V(mode)])

    def set_ref_speeds(self, speeds) -> None:
        """Reference speeds of every joint, degrees/second (``set vels (...)``)."""
        self._rpc([V("set"), V("vels"), [float(v) for v in speeds]])

    def position_move(self, targets) -> None:
        """Targets of every joint, degrees (``set poss (...)``)."""
        self._rpc([V("set"), V("poss"), [float(v) for v in targets]])

    def stop(self) -> None:
        """``set stos`` on the stop connection."""
        self._rpc([V("set"), V("stos")], port=self.stop_port)


class YarpBackend(RobotBackend):
    """Real iCub (or iCub simulator) over YARP's text carrier.

    Parameters
    ----------
    specs : dict of str to PartSpec
        Parts and joint names; limits are replaced by the robot's at :meth:`connect`.
    resolver : NameServerClient
    ports : dict
        Port names: ``head``, ``right_arm``, ``emotions``, ``face_raw``, ``gaze``, ``blinker`` (``{robot}`` is
        replaced by the robot prefix; ``""`` = not used).
    robot : str (default: "/icub")
        Port prefix (``/icubSim`` for the simulator).
    client_name : str
        Our name, sent with ``CONNECT``.
    timeout, connect_timeout : float
        Seconds for every socket operation / connect.
    reconnect_attempts : int, reconnect_backoff : float
    emotions_reply : bool (default: True)
        The emotions port answers ``[ok]`` (False: send with ``do``, expect nothing).
    blinker_pause, blinker_resume : str
        Commands of the blinker module.
    set_position_mode : bool (default: True)
        When arming, put joints that are not in position mode into it (else refuse to arm).
    stop_connection : bool (default: True)
        Dedicated connection per part for ``set stos``.
    vocab_style : str (default: "bare")
    command_log : CommandLog, optional
    """

    kind = "yarp"
    is_real = True

    def __init__(self, specs: dict, resolver: NameServerClient, ports: dict, robot: str = "/icub",
                 client_name: str = "/dmp_recognition/icub_controller", timeout: float = 0.5,
                 connect_timeout: float = 1.0, reconnect_attempts: int = 2, reconnect_backoff: float = 0.2,
                 emotions_reply: bool = True, blinker_pause: str = "stop", blinker_resume: str = "start",
                 set_position_mode: bool = True, stop_connection: bool = True, vocab_style: str = "bare",
                 command_log: CommandLog | None = None):
        super().__init__(specs, command_log)
        self.robot = robot
        self.resolver = resolver
        self.port_names = {k: (v or "").replace("{robot}", robot) for k, v in ports.items()}
        for part in specs:
            if not self.port_names.get(part):
                raise RobotConfigError(f"yarp.ports.{part}: no controlboard port configured")
        self.client_name = client_name
        self._port_args = dict(resolver=resolver, client_name=client_name, timeout=timeout,
                               connect_timeout=connect_timeout, attempts=reconnect_attempts,
                               backoff=reconnect_backoff, log=self.command_log)
        self.emotions_reply = emotions_reply
        self.blinker_pause_cmd, self.blinker_resume_cmd = blinker_pause, blinker_resume
        self.set_position_mode = set_position_mode
        self.vocab_style = vocab_style
        self.boards: dict = {}
        for part in specs:
            name = self.port_names[part]
            stop = YarpPort(name, **self._port_args) if stop_connection else None
            self.boards[part] = ControlBoardClient(YarpPort(name, **self._port_args), stop, vocab_style)
        self._ports: dict = {}
        for key in ("emotions", "face_raw", "gaze", "blinker"):
            if self.port_names.get(key):
                self._ports[key] = YarpPort(self.port_names[key], **self._port_args)
        gaze = self.port_names.get("gaze", "")
        self.has_gaze_controller = bool(gaze)
        self.gaze_stream = gaze.endswith(":i") or gaze.endswith("xd")
        self._hw_limits: dict = {}
        self._face = FaceState()
        self._face_lock = threading.Lock()
        self.connected = False

    @classmethod
    def from_config(cls, specs: dict, y: dict, clock, command_log: CommandLog) -> YarpBackend:
        """Build from the ``yarp:`` section of config/icub.yaml."""
        ns = y.get("name_server") or {}
        host, port = ns.get("host") or "", int(ns.get("port", 10000))
        if not host:
            host, port = read_yarp_conf(ns.get("conf_file") or None)
        client = y.get("client_name", "/dmp_recognition/icub_controller")
        timeout = float(y.get("timeout", 0.5))
        resolver = NameServerClient(host, port, client, float(y.get("connect_timeout", 1.0)),
                                    ns.get("protocol", "connect"), command_log)
        ports = {"head": "{robot}/head/rpc:i", "right_arm": "{robot}/right_arm/rpc:i",
                 "emotions": "{robot}/face/emotions/in"}
        ports.update(y.get("ports") or {})
        return cls(specs, resolver, ports, y.get("robot", "/icub"), client, timeout,
                   float(y.get("connect_timeout", 1.0)), int(y.get("reconnect_attempts", 2)),
                   float(y.get("reconnect_backoff", 0.2)), bool(y.get("emotions_reply", True)),
                   str(y.get("blinker_pause", "stop")), str(y.get("blinker_resume", "start")),
                   bool(y.get("set_position_mode", True)), bool(y.get("stop_connection", True)),
                   str(y.get("vocab_style", "bare")), command_log)

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Connect every controlboard, check its number of axes, read its limits (``get llim``)."""
        for part, cb in self.boards.items():
            spec = self.spec(part)
            n = cb.axes()
            if n != spec.n:
                raise YarpError(f"{cb.port.name} reports {n} axes, the {part} configuration has {spec.n} joints")
            lims = [cb.limits(j) for j in range(n)]
            self._hw_limits[part] = (np.array([a for a, _ in lims]), np.array([b for _, b in lims]))
        self.connected = True

    def close(self) -> None:
        """Close every connection (sends ``q``)."""
        for cb in self.boards.values():
            cb.port.close()
            if cb.stop_port is not cb.port:
                cb.stop_port.close()
        for p in self._ports.values():
            p.close()
        super().close()

    def hardware_limits(self, part: str):
        """Limits read with ``get llim`` at connect (degrees), or None before."""
        return self._hw_limits.get(part)

    # ------------------------------------------------------------------ state and motion
    def positions(self, part: str) -> np.ndarray:
        """``get encs`` of ``part``, degrees."""
        enc = self.boards[part].encoders()
        if enc.shape != (self.spec(part).n,):
            raise YarpProtocolError(f"{part}: got {enc.size} encoders, expected {self.spec(part).n}")
        return enc

    def motion_done(self, part: str) -> bool:
        """``get dons`` of ``part``."""
        return self.boards[part].motion_done()

    def ensure_position_mode(self, part: str) -> None:
        """Every joint of ``part`` in ``pos`` mode (set it when ``set_position_mode``), else ControlModeError."""
        cb = self.boards[part]
        for j in range(self.spec(part).n):
            mode = cb.control_mode(j)
            if mode == "pos":
                continue
            if not self.set_position_mode:
                raise ControlModeError(f"{part} joint {j} ({self.spec(part).joints[j]}) is in mode {mode!r}, "
                                       f"not position")
            cb.set_control_mode(j, "pos")
            mode = cb.control_mode(j)
            if mode != "pos":
                raise ControlModeError(f"{part} joint {j} ({self.spec(part).joints[j]}) stays in mode {mode!r} "
                                       f"after set icmd cmod {j} pos (hardware fault? idle?)")

    def move(self, part: str, targets, speeds) -> None:
        """``set vels`` then ``set poss`` (ctpService pattern)."""
        cb = self.boards[part]
        cb.set_ref_speeds(np.abs(np.asarray(speeds, dtype=float)))
        cb.position_move(np.asarray(targets, dtype=float))

    def stop(self, part: str) -> None:
        """``set stos`` of ``part`` (dedicated connection)."""
        self.boards[part].stop()

    # ------------------------------------------------------------------ face, gaze, blinker
    def _port(self, key: str) -> YarpPort:
        p = self._ports.get(key)
        if p is None:
            raise UnsupportedCommand(f"no YARP port configured for {key} (yarp.ports.{key})")
        return p

    def _expect_ok(self, port: YarpPort, text: str) -> None:
        line = port.rpc(text)
        r = parse_reply(line)
        if not r.ok:
            raise YarpCommandFailed(f"{port.name}: '{text}' answered {line!r}")

    def set_face(self, part: str, emotion: str) -> None:
        """``set <part> <emotion>`` to the emotionInterface."""
        port = self._port("emotions")
        text = format_bottle([V("set"), V(part), V(emotion)], self.vocab_style)
        if self.emotions_reply:
            self._expect_ok(port, text)
        else:
            port.write(text)
        with self._face_lock:
            for p in ("leb", "reb", "mou", "eli") if part == "all" else (part,):
                setattr(self._face, {"leb": "left_eyebrow", "reb": "right_eyebrow", "mou": "mouth",
                                     "eli": "eyelids"}[p], emotion)

    def set_face_raw(self, code: str) -> None:
        """Raw code: alone with ``do`` to the raw port when configured, else ``set raw <code>`` to emotions."""
        if "face_raw" in self._ports:
            self._ports["face_raw"].write(code)
        else:
            port = self._port("emotions")
            text = format_bottle([V("set"), V("raw"), code], self.vocab_style)
            if self.emotions_reply:
                self._expect_ok(port, text)
            else:
                port.write(text)
        with self._face_lock:
            attr = {"L": "left_eyebrow", "R": "right_eyebrow", "M": "mouth", "S": "eyelids"}.get(code[:1])
            if attr:
                setattr(self._face, attr, code)

    def face_state(self) -> FaceState:
        """Face as last commanded (the face has no read-back)."""
        with self._face_lock:
            return self._face.copy()

    def look_at(self, point) -> None:
        """Fixation point (root frame, metres): ``do x y z`` to xd:i, or ``look 3D (x y z)`` expecting [ack]."""
        p = [float(v) for v in np.asarray(point, dtype=float).reshape(3)]
        port = self._port("gaze")
        if self.gaze_stream:
            port.write(format_bottle(p))
        else:
            self._expect_ok(port, format_bottle([V("look"), V("3D"), p], self.vocab_style))

    def has_external_blinker(self) -> bool:
        """True when a blinker rpc port is configured."""
        return "blinker" in self._ports

    def pause_blinker(self) -> None:
        """Send the pause command (default ``stop``) to the blinker."""
        self._expect_ok(self._port("blinker"), self.blinker_pause_cmd)

    def resume_blinker(self) -> None:
        """Send the resume command (default ``start``) to the blinker."""
        self._expect_ok(self._port("blinker"), self.blinker_resume_cmd)

    def ping(self) -> None:
        """``get encs`` on every part."""
        for p in self.parts():
            self.positions(p)
