"""YARP backend: controlboard RPC per part, face through emotionInterface, gaze through iKinGazeCtrl, all over
the text carrier (:mod:`dmp_recognition.robot.yarp_text`). Degrees toward YARP.

Controlboard (``/<robot>/<part>/rpc:i``): ``get axes``, ``get encs``, ``get dons``, ``get llim <j>``,
``get icmd cmod <j>`` / ``set icmd cmod <j> pos``, ``set vels (...)``, ``set poss (...)``, ``set stos``.
A move is the ctpService pattern: reference speeds, then ``set poss``. A move is done when ``get dons`` says so
*or* when the encoders stay within ``done_tolerance_deg`` of the targets for ``done_samples`` reads (real
fakeMotionControl never reports done). Face (``/<robot>/face/emotions/in``): ``set leb sur``, ``set reb sur``,
``set raw S24`` (or the raw code alone with ``do`` to ``/<robot>/face/raw/in``). Gaze: three floats with ``do``
to ``/iKinGazeCtrl/xd:i``, or ``look 3D (x y z)`` to ``/iKinGazeCtrl/rpc`` (reply ``[ack]``). Blinker: ``stop`` /
``start`` to its rpc port.

Connections and their sender names (YARP keeps one connection per sender name and port): ``<client_name>/<pid>``
(``<pid>-<k>`` for the k-th backend of a process) followed by ``/<part>/cmd`` and ``/<part>/stop`` for each
controlboard and ``/emotions/cmd``, ``/face_raw/cmd``, ``/gaze/cmd``, ``/blinker/cmd``. The stop connections are
opened when arming (:meth:`YarpBackend.prepare_stop`), so an e-stop needs neither the name server nor the
command connection; when the stop connection is gone the stop falls back to the live command connection, then
reconnects both, and reports failure when ``set stos`` could not be delivered.
"""

from __future__ import annotations

import functools
import logging
import threading
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from dmp_recognition import schema
from dmp_recognition.robot.backend import CommandLog, RobotBackend
from dmp_recognition.robot.bottle import Vocab, format_bottle, parse_reply
from dmp_recognition.robot.errors import (
    BackendError,
    ControlModeError,
    RobotConfigError,
    UnsupportedCommand,
    YarpCommandFailed,
    YarpError,
    YarpNak,
    YarpProtocolError,
    YarpTimeout,
)
from dmp_recognition.robot.model import FaceState
from dmp_recognition.robot.yarp_text import NameServerClient, YarpPort, connection_name, instance_name

V = Vocab
log = logging.getLogger("dmp_recognition.robot.yarp")

Seconds = Annotated[float, Field(gt=0, le=60)]


@schema.section
@dataclass
class NameServerSection:
    """``yarp.name_server``: where the YARP name server is.

    ``host`` empty: read ``<ip> <port>`` from the YARP 3 conf file of ``namespace`` (empty: ``$YARP_NAMESPACE``,
    else ``yarp_namespace.conf``, else ``/root``) in ``$YARP_CONFIG_HOME`` / ``$XDG_CONFIG_HOME/yarp`` /
    ``~/.config/yarp``, or from ``conf_file`` when set.
    """

    host: str = ""
    port: Annotated[int, Field(ge=1, le=65535)] = 10000
    namespace: str = ""
    conf_file: str = ""
    protocol: Literal["connect", "legacy"] = "connect"


@schema.section
@dataclass
class YarpPortsSection:
    """``yarp.ports``: port names (``{robot}`` = the robot prefix; ``""`` = not used)."""

    head: str = "{robot}/head/rpc:i"
    right_arm: str = "{robot}/right_arm/rpc:i"
    emotions: str = "{robot}/face/emotions/in"
    face_raw: str = ""
    gaze: str = ""
    blinker: str = ""


@schema.section
@dataclass
class YarpSection:
    """``yarp:`` section of config/icub.yaml (seconds, degrees)."""

    robot: str = "/icub"
    client_name: str = "/dmp_recognition/icub_controller"
    name_server: NameServerSection = field(default_factory=NameServerSection)
    timeout: Seconds = 0.5
    connect_timeout: Seconds = 1.0
    reconnect_attempts: Annotated[int, Field(ge=1, le=20)] = 2
    reconnect_backoff: Annotated[float, Field(ge=0, le=10)] = 0.2
    vocab_style: Literal["bare", "brackets"] = "bare"
    stop_connection: bool = True
    stop_attempts: Annotated[int, Field(ge=1, le=10)] = 1
    ports: YarpPortsSection = field(default_factory=YarpPortsSection)
    emotions_reply: Literal["auto", True, False] = "auto"
    emotions_detect_timeout: Seconds = 0.3
    blinker_pause: str = "stop"
    blinker_resume: str = "start"
    set_position_mode: bool = True
    done_tolerance_deg: Annotated[float, Field(gt=0, le=10)] = 0.5
    done_samples: Annotated[int, Field(ge=1, le=100)] = 3


def normalise_robot(robot: str) -> str:
    """Robot port prefix with exactly one leading slash (``icubSim`` -> ``/icubSim``; ``""`` stays ``""``)."""
    robot = (robot or "").strip().strip("/")
    return f"/{robot}" if robot else ""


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
        self.stop_port = stop_port
        self.vocab_style = vocab_style
        self.n: int | None = None  # joints, once read with axes()

    def _rpc(self, items, echo=(), read: bool = False, port: YarpPort | None = None):
        port = port or self.port
        text = format_bottle(items, self.vocab_style)
        line = port.rpc(text, retry=read)
        r = parse_reply(line, echo)
        if r.status == "nak":
            raise YarpNak(
                f"{port.name} answered [nak] to '{text}': it does not understand the classic "
                f"controlboard text vocabulary (YARP 4 serves it elsewhere, e.g. <part>/nws/rpc:i? "
                f"set yarp.ports)"
            )
        if not r.ok:
            raise YarpCommandFailed(f"{port.name}: '{text}' answered {line!r}")
        return r

    def axes(self) -> int:
        """Number of joints (``get axes``)."""
        r = self._rpc([V("get"), V("axes")], ("axes",), read=True)
        try:
            self.n = int(r.values[0])
        except (IndexError, TypeError, ValueError):
            raise YarpProtocolError(f"{self.port.name}: cannot read axes from {r.text!r}") from None
        return self.n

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
        """(min, max) position limits of joint ``j``, degrees (``get llim j``). The index is checked here: YARP 3.12
        answers another joint's limits for an index out of range."""
        n = self.n if self.n is not None else self.axes()
        if not 0 <= int(j) < n:
            raise YarpCommandFailed(
                f"{self.port.name}: joint {j} out of range (the part has {n} joints); 'get llim {j}' not sent"
            )
        r = self._rpc([V("get"), V("llim"), int(j)], ("llim",), read=True)
        nums = [v for v in r.values if isinstance(v, (int, float))]
        if len(nums) == 3 and int(nums[0]) == j:  # some servers echo the joint index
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

    def stop_text(self) -> str:
        """The bottle text of a stop of every joint (``set stos``)."""
        return format_bottle([V("set"), V("stos")], self.vocab_style)

    def stop(self) -> None:
        """``set stos`` on the stop connection (else the command connection), no fallback."""
        self._rpc([V("set"), V("stos")], port=self.stop_port or self.port)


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
        Port prefix, with or without the leading slash (``icubSim`` = ``/icubSim``).
    client_name : str
        Base of our sender names (see the module docstring for the full names).
    timeout, connect_timeout : float
        Seconds for every socket operation / connect.
    reconnect_attempts : int, reconnect_backoff : float
        Connection attempts per call (also while the name server has not got the port registered again) and the
        seconds between them.
    emotions_reply : "auto", True or False (default: "auto")
        Whether the emotions port answers: ``auto`` waits ``emotions_detect_timeout`` s for the first reply and,
        when none comes, treats the port as a plain reader (commands sent, no reply awaited from then on).
    blinker_pause, blinker_resume : str
        Commands of the blinker module.
    set_position_mode : bool (default: True)
        When arming, put joints that are not in position mode into it (else refuse to arm).
    stop_connection : bool (default: True)
        Dedicated connection per part for ``set stos``.
    vocab_style : str (default: "bare")
    command_log : CommandLog, optional
    stop_attempts : int (default: 1)
        Rounds of (stop connection, command connection, then both reconnected) before a stop is reported failed
        (the controller's e-stop sends every stop twice, so it retries anyway).
    done_tolerance_deg : float, done_samples : int
        Encoder-based motion-done detection: within this many degrees of every target for this many reads.
    emotions_detect_timeout : float
        Seconds the ``auto`` mode waits for the face's first reply.
    """

    kind = "yarp"
    is_real = True

    def __init__(
        self,
        specs: dict,
        resolver: NameServerClient,
        ports: dict,
        robot: str = "/icub",
        client_name: str = "/dmp_recognition/icub_controller",
        timeout: float = 0.5,
        connect_timeout: float = 1.0,
        reconnect_attempts: int = 2,
        reconnect_backoff: float = 0.2,
        emotions_reply="auto",
        blinker_pause: str = "stop",
        blinker_resume: str = "start",
        set_position_mode: bool = True,
        stop_connection: bool = True,
        vocab_style: str = "bare",
        command_log: CommandLog | None = None,
        stop_attempts: int = 1,
        done_tolerance_deg: float = 0.5,
        done_samples: int = 3,
        emotions_detect_timeout: float = 0.3,
    ):
        super().__init__(specs, command_log)
        if emotions_reply not in ("auto", True, False):
            raise RobotConfigError(f"yarp.emotions_reply: {emotions_reply!r} not in (auto, true, false)")
        self.robot = normalise_robot(robot)
        self.resolver = resolver
        self.port_names = {k: (v or "").replace("{robot}", self.robot) for k, v in ports.items()}
        for part in specs:
            if not self.port_names.get(part):
                raise RobotConfigError(f"yarp.ports.{part}: no controlboard port configured")
        self.client_name = client_name
        self.instance = instance_name(client_name)
        self._new_port = functools.partial(
            YarpPort,
            resolver=resolver,
            timeout=timeout,
            connect_timeout=connect_timeout,
            attempts=reconnect_attempts,
            backoff=reconnect_backoff,
            log=self.command_log,
        )
        self.emotions_reply = emotions_reply
        self.emotions_detect_timeout = float(emotions_detect_timeout)
        self._face_replies: bool | None = None if emotions_reply == "auto" else bool(emotions_reply)
        self.blinker_pause_cmd, self.blinker_resume_cmd = blinker_pause, blinker_resume
        self.set_position_mode = set_position_mode
        self.vocab_style = vocab_style
        self.stop_attempts = max(1, int(stop_attempts))
        self.done_tolerance_deg = float(done_tolerance_deg)
        self.done_samples = max(1, int(done_samples))
        self.boards: dict = {}
        for part in specs:
            name = self.port_names[part]
            cmd = self._new_port(name, client_name=connection_name(self.instance, part, "cmd"))
            stop = (
                self._new_port(name, client_name=connection_name(self.instance, part, "stop"))
                if stop_connection
                else None
            )
            self.boards[part] = ControlBoardClient(cmd, stop, vocab_style)
        self._ports: dict = {}
        for key in ("emotions", "face_raw", "gaze", "blinker"):
            if self.port_names.get(key):
                self._ports[key] = self._new_port(
                    self.port_names[key], client_name=connection_name(self.instance, key, "cmd")
                )
        gaze = self.port_names.get("gaze", "")
        self.has_gaze_controller = bool(gaze)
        self.gaze_stream = gaze.endswith(":i") or gaze.endswith("xd")
        self._hw_limits: dict = {}
        self._targets: dict = {}  # part -> last commanded targets (deg), for encoder-based done detection
        self._settled: dict = {}  # part -> consecutive encoder reads within tolerance
        self._face = FaceState()
        self._face_lock = threading.Lock()
        self.connected = False

    @classmethod
    def from_config(cls, specs: dict, y, clock, command_log: CommandLog) -> YarpBackend:
        """Build from the ``yarp:`` section of config/icub.yaml (a :class:`YarpSection` or a mapping, validated)."""
        if not isinstance(y, YarpSection):
            y = schema.validate(YarpSection, y or {}, where="yarp")
        ns = y.name_server
        client = y.client_name
        if ns.host:
            resolver = NameServerClient(ns.host, ns.port, client, y.connect_timeout, ns.protocol, command_log)
        else:
            try:
                resolver = NameServerClient.from_conf(
                    ns.conf_file or None, ns.namespace or None, client, y.connect_timeout, ns.protocol, command_log
                )
            except YarpError as e:
                raise RobotConfigError(f"yarp.name_server: {e}") from None
        ports = schema.to_dict(y.ports)
        return cls(
            specs,
            resolver,
            ports,
            y.robot,
            client,
            y.timeout,
            y.connect_timeout,
            y.reconnect_attempts,
            y.reconnect_backoff,
            y.emotions_reply,
            y.blinker_pause,
            y.blinker_resume,
            y.set_position_mode,
            y.stop_connection,
            y.vocab_style,
            command_log,
            y.stop_attempts,
            y.done_tolerance_deg,
            y.done_samples,
            y.emotions_detect_timeout,
        )

    def connection_names(self) -> dict:
        """Sender name of every connection, ``{(key, role): name}``."""
        out = {}
        for part, cb in self.boards.items():
            out[(part, "cmd")] = cb.port.client_name
            if cb.stop_port is not None:
                out[(part, "stop")] = cb.stop_port.client_name
        for key, p in self._ports.items():
            out[(key, "cmd")] = p.client_name
        return out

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

    def prepare_stop(self) -> list:
        """Open every part's stop connection now (called when arming) so an e-stop needs no name server; returns
        warnings for the parts whose stop connection could not be opened (their stop falls back to the command
        connection)."""
        warnings = []
        for part, cb in self.boards.items():
            if cb.stop_port is None:
                continue
            try:
                cb.stop_port.connect()
            except BackendError as e:
                warnings.append(f"{part}: stop connection not opened ({e}); stops use the command connection")
                self.command_log.add("fail", cb.port.name, warnings[-1])
        return warnings

    def close(self) -> None:
        """Close every connection (sends ``q``; no motion command)."""
        for cb in self.boards.values():
            cb.port.close()
            if cb.stop_port is not None:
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
        """True when ``get dons`` says so, or when the encoders have been within ``done_tolerance_deg`` of the last
        targets for ``done_samples`` consecutive reads (``get dons`` may stay 0 forever)."""
        if self.boards[part].motion_done():
            self._settled[part] = 0
            return True
        target = self._targets.get(part)
        if target is None:
            return True  # nothing commanded since the last stop
        enc = self.positions(part)
        if np.all(np.abs(enc - target) <= self.done_tolerance_deg):
            self._settled[part] = self._settled.get(part, 0) + 1
        else:
            self._settled[part] = 0
        return self._settled[part] >= self.done_samples

    def ensure_position_mode(self, part: str) -> None:
        """Every joint of ``part`` in ``pos`` mode (set it when ``set_position_mode``), else ControlModeError."""
        cb = self.boards[part]
        for j in range(self.spec(part).n):
            mode = cb.control_mode(j)
            if mode == "pos":
                continue
            if not self.set_position_mode:
                raise ControlModeError(
                    f"{part} joint {j} ({self.spec(part).joints[j]}) is in mode {mode!r}, not position"
                )
            cb.set_control_mode(j, "pos")
            mode = cb.control_mode(j)
            if mode != "pos":
                raise ControlModeError(
                    f"{part} joint {j} ({self.spec(part).joints[j]}) stays in mode {mode!r} "
                    f"after set icmd cmod {j} pos (hardware fault? idle?)"
                )

    def move(self, part: str, targets, speeds) -> None:
        """``set vels`` then ``set poss`` (ctpService pattern)."""
        cb = self.boards[part]
        t = np.asarray(targets, dtype=float)
        cb.set_ref_speeds(np.abs(np.asarray(speeds, dtype=float)))
        self._settled[part] = 0
        self._targets[part] = t.copy()
        cb.position_move(t)

    def stop_parts(self, parts) -> dict:
        """Stop the parts in parallel (one thread each: a silent part does not delay the others); returns
        ``{part: reason}`` for those whose stop was not delivered."""
        parts = list(parts)
        failed: dict = {}

        def one(p):
            try:
                self.stop(p)
            except Exception as e:  # noqa: BLE001 - every failure is reported to the caller
                failed[p] = str(getattr(e, "reason", e))

        if len(parts) == 1:
            one(parts[0])
            return failed
        threads = [threading.Thread(target=one, args=(p,), name=f"stop {p}", daemon=True) for p in parts]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return failed

    def stop(self, part: str) -> None:
        """``set stos`` of ``part``: the stop connection, else the live command connection, then both reconnected,
        ``stop_attempts`` rounds; YarpError naming every failure when no ``[ok]`` came back."""
        cb = self.boards[part]
        text = cb.stop_text()
        self._targets.pop(part, None)
        errors = []
        for _ in range(self.stop_attempts):
            for port, fresh in ((cb.stop_port, False), (cb.port, False), (cb.stop_port, True), (cb.port, True)):
                if port is None or (not fresh and not port.is_connected):
                    continue
                try:
                    line = port.rpc(text) if fresh else port.try_rpc(text)
                except BackendError as e:
                    errors.append(f"{port.client_name}: {e}")
                    continue
                r = parse_reply(line)
                if r.ok:
                    return
                errors.append(f"{port.client_name}: answered {line!r}")
        msg = f"{part}: set stos NOT delivered to {cb.port.name} ({'; '.join(errors) or 'no connection'})"
        self.command_log.add("fail", cb.port.name, msg)
        raise YarpError(msg)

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

    @property
    def face_replies(self) -> bool | None:
        """Whether the emotions port answers (None: not known yet, ``auto`` mode before the first command)."""
        return self._face_replies

    def _face_send(self, port: YarpPort, text: str) -> None:
        if self._face_replies is True:
            self._expect_ok(port, text)
        elif self._face_replies is False:
            port.write(text)
        else:
            try:
                line = port.rpc(text, timeout=self.emotions_detect_timeout)
            except YarpTimeout:
                self._face_replies = False
                msg = (
                    f"no reply within {self.emotions_detect_timeout} s: a plain reader; face commands are sent "
                    f"without waiting from now on (yarp.emotions_reply: auto)"
                )
                self.command_log.add("note", port.name, msg)
                log.warning("%s: %s", port.name, msg)
                return
            self._face_replies = True
            r = parse_reply(line)
            if not r.ok:
                raise YarpCommandFailed(f"{port.name}: '{text}' answered {line!r}")

    def set_face(self, part: str, emotion: str) -> None:
        """``set <part> <emotion>`` to the emotionInterface."""
        port = self._port("emotions")
        self._face_send(port, format_bottle([V("set"), V(part), V(emotion)], self.vocab_style))
        with self._face_lock:
            for p in ("leb", "reb", "mou", "eli") if part == "all" else (part,):
                setattr(
                    self._face,
                    {"leb": "left_eyebrow", "reb": "right_eyebrow", "mou": "mouth", "eli": "eyelids"}[p],
                    emotion,
                )

    def set_face_raw(self, code: str) -> None:
        """Raw code: alone with ``do`` to the raw port when configured, else ``set raw <code>`` to emotions."""
        if "face_raw" in self._ports:
            self._ports["face_raw"].write(code)
        else:
            self._face_send(self._port("emotions"), format_bottle([V("set"), V("raw"), code], self.vocab_style))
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
