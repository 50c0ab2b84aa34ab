"""VZ4000 device simulator: streams trials (the on-disk trial format) as a VZ4000 relay would.

Modes (how the frames leave the simulator):

``udp``  Astrobee relay: one float64 datagram per frame sent to ``host:port`` (default 127.0.0.1:9090);
         ``framing="ascii"`` sends one ASCII line per datagram instead.
``tcp``  KU relay: a TCP server on ``host:port`` (port 0 picks a free port) streaming ASCII lines to every
         connected client.
``pty``  a pseudo-terminal standing in for the serial line, ASCII lines; the slave path is
         :attr:`Vz4000Simulator.pty_path` and, with ``link``, a symlink that follows it across disconnects.

Markers: the trial's hand is the configured marker with role ``wrist``; each trial object is the configured
marker of the same name (``config/vz4000.yaml``: wrist (1,1), LO (1,2), RO (1,3)). World positions (m) are
turned into device coordinates with the inverse of the driver's calibration and metres -> device units, so the
driver recovers world metres. NaN (occluded) hand samples are sent as zeros (not visible).

Timeline: a rest of ``rest_s / 2`` holding the first pose, then the trials one after another; between two
trials the last pose is held, the wrist is hidden for ``transition_s`` (it "leaves the volume" while the actor
returns to the start) and the next start pose is held, ``rest_s`` in all; a final rest of ``rest_s / 2``.
Frames are sampled at ``rate_hz`` (default: the trial set's rate) by linear interpolation of the trial and sent
at wall-clock times ``t0 + k / (rate_hz * speed)``.

Faults (each drawn per frame with its probability, seeded): ``drop_prob`` (frame not sent), ``repeat_prob``
(frame sent again half a period later, as a relay polling faster than the tracker), ``half_prob`` (a
half-updated frame — some markers still holding the previous values — sent first, the complete frame a quarter
period later), ``corrupt_prob`` (bytes damaged detectably: garbage inserted in a line, a datagram truncated or a
coordinate overwritten with NaN); ``disconnect_every_s`` / ``disconnect_for_s`` (server closed / pty removed /
UDP silent). ``noise_mm`` adds white noise to the device coordinates.

Progress is reported through ``on_event(SimEvent)`` (kinds ``listening``, ``start``, ``end``, ``done``,
``down``, ``up``), :attr:`Vz4000Simulator.current_trial`, and optionally as
``dmp_recognition_lcm.sim_trial_event_t`` on an LCM side channel (``start``, ``end``, ``done``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, read_trials
from dmp_recognition.mocap.config import DriverConfig, load_config
from dmp_recognition.mocap.errors import ConfigError, LcmOpenError, SimulatorError
from dmp_recognition.mocap.framing import ID_STYLES, AsciiLineFraming, AstrobeeFraming

MODES = ("udp", "tcp", "pty")
DEFAULT_UDP_TARGET = ("127.0.0.1", 9090)
DEFAULT_TCP_BIND = ("127.0.0.1", 12345)
CLIENT_SEND_TIMEOUT_S = 0.2
_GARBAGE = bytes(range(0x80, 0x100)) + b"#$%&*?@[]^{|}~QXZ"  # never valid inside a number or an id


@dataclass
class SimOptions:
    """Simulator options (rates Hz, times seconds, noise mm, probabilities per frame).

    Attributes
    ----------
    rate_hz : float or None (default: None, the trial set's rate)
    speed : float (default: 1)
        Playback speed (2: twice real time); device time always advances at ``1 / rate_hz`` per frame.
    noise_mm : float (default: 0)
        White noise added to every device coordinate, mm (standard deviation).
    rest_noise_mm : float (default: 0.3)
        White noise on the wrist in the frames the simulator adds itself (lead-in and rests between trials), mm:
        a real wrist never holds still exactly; the trial frames stay exactly as recorded.
    drop_prob, repeat_prob, half_prob, corrupt_prob : float (default: 0)
    disconnect_every_s : float or None (default: None)
    disconnect_for_s : float (default: 1)
    rest_s : float (default: 1)
    transition_s : float (default: 0.2)
    loop : bool (default: False)
        Start again from the first trial after the last.
    seed : int (default: 0)
    device_time_start : float (default: 0)
        Device time of the first frame (ASCII framing), s.
    device_time_wrap : float or None (default: None)
        Device time is sent modulo this period (s), to exercise the driver's unwrapping.
    astrobee_time : {"host", "device"} (default: "host")
        Timestamp of Astrobee datagrams: the sender's Unix time (as the relay) or the device time.
    ascii_id_style : {"channel", "pair"} (default: "channel")
        ``Channel<led>`` (KU) or ``<tcm>:<led>`` marker ids.
    ascii_decimals : int (default: 3)
        Decimals of the ASCII coordinates (mm).
    record_send_times : bool (default: False)
        Keep ``(device_time, send Unix time, device mm (M, 3))`` of every complete frame sent in
        :attr:`Vz4000Simulator.send_log` (benchmarks and tests).
    wait_for_client : bool (default: False)
        tcp mode: start the timeline only once a client has connected (so no trial frame is lost).
    """

    rate_hz: float | None = None
    speed: float = 1.0
    noise_mm: float = 0.0
    rest_noise_mm: float = 0.3
    drop_prob: float = 0.0
    repeat_prob: float = 0.0
    half_prob: float = 0.0
    corrupt_prob: float = 0.0
    disconnect_every_s: float | None = None
    disconnect_for_s: float = 1.0
    rest_s: float = 1.0
    transition_s: float = 0.2
    loop: bool = False
    seed: int = 0
    device_time_start: float = 0.0
    device_time_wrap: float | None = None
    astrobee_time: str = "host"
    ascii_id_style: str = "channel"
    ascii_decimals: int = 3
    record_send_times: bool = False
    wait_for_client: bool = False

    def validate(self) -> None:
        """Raise :class:`SimulatorError` for an invalid option."""
        for name, v in asdict(self).items():
            if isinstance(v, float) and not math.isfinite(v):
                raise SimulatorError(f"{name} must be a finite number, got {v}")
        for name in ("drop_prob", "repeat_prob", "half_prob", "corrupt_prob"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise SimulatorError(f"{name} must be in [0, 1], got {v}")
        if not self.speed > 0:
            raise SimulatorError(f"speed must be > 0, got {self.speed}")
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise SimulatorError(f"rate_hz must be > 0, got {self.rate_hz}")
        for name in ("noise_mm", "rest_noise_mm", "rest_s", "transition_s", "disconnect_for_s"):
            if getattr(self, name) < 0:
                raise SimulatorError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.transition_s > self.rest_s:
            raise SimulatorError(f"transition_s ({self.transition_s}) must not exceed rest_s ({self.rest_s})")
        if self.disconnect_every_s is not None and not self.disconnect_every_s > 0:
            raise SimulatorError("disconnect_every_s must be > 0")
        if self.device_time_wrap is not None and not self.device_time_wrap > 0:
            raise SimulatorError("device_time_wrap must be > 0")
        if self.astrobee_time not in ("host", "device"):
            raise SimulatorError(f"astrobee_time must be 'host' or 'device', got {self.astrobee_time!r}")
        if self.ascii_id_style not in ID_STYLES:
            raise SimulatorError(f"ascii_id_style must be one of {ID_STYLES}")


@dataclass
class SimEvent:
    """Something the simulator did: ``kind`` is listening / start / end / done / down / up."""

    kind: str
    host_time: float
    trial_index: int = -1
    num_trials: int = 0
    trial_id: str = ""
    behaviour: str = ""
    object: str = ""
    device_time: float = math.nan
    num_frames: int = 0
    detail: dict = field(default_factory=dict)

    def to_json(self) -> str:
        """One JSON line."""
        d = asdict(self)
        d["event"] = d.pop("kind")
        if not math.isfinite(d["device_time"]):
            d["device_time"] = None
        return json.dumps(d)


@dataclass
class _Frame:
    world: np.ndarray          # (M, 3) m, NaN rows invisible
    trial_index: int | None
    first: bool = False
    last: bool = False
    num_frames: int = 0


def resample_trial(trial: Trial, rate_hz: float, marker_order: Sequence[str]) -> np.ndarray:
    """World positions (m) of the trial sampled at ``rate_hz`` from its first time: shape (n, M, 3).

    ``marker_order[0]`` is the hand, the others object names. A sample whose neighbouring trial samples are
    not both visible is NaN.
    """
    t = trial.t
    n = int(math.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    tt = t[0] + np.arange(n) / rate_hz
    series = [trial.hand] + [np.broadcast_to(trial.objects[name], trial.hand.shape) for name in marker_order[1:]]
    out = np.empty((n, len(series), 3))
    exact = n == t.shape[0] and np.allclose(tt, t, atol=1e-9)
    for j, x in enumerate(series):
        if exact:
            out[:, j] = x
            continue
        for d in range(3):
            out[:, j, d] = np.interp(tt, t, x[:, d])
        if np.isnan(x).any():
            bad = np.isnan(x).any(axis=1)
            hi = np.clip(np.searchsorted(t, tt, side="left"), 0, t.shape[0] - 1)
            lo = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.shape[0] - 1)
            out[bad[hi] | bad[lo], j] = np.nan
    return out


class Vz4000Simulator:
    """Stream trials as a VZ4000 relay (see the module docstring).

    Parameters
    ----------
    trials : sequence of Trial or TrialSet
        3-D trials in metres; their objects must be configured markers.
    config : DriverConfig, optional
        Markers, calibration and units (default: ``config/vz4000.yaml``).
    mode : {"udp", "tcp", "pty"}, optional (default: "tcp")
    host, port : optional
        UDP target or TCP bind address (defaults 127.0.0.1:9090 / 127.0.0.1:12345; TCP port 0 = free port).
    framing : {"astrobee", "ascii"}, optional
        Default: astrobee for udp, ascii otherwise (astrobee needs udp).
    link : str, optional
        pty mode: symlink kept pointing to the current slave device.
    options : SimOptions, optional
    on_event : callable, optional
        ``on_event(SimEvent)``, called in the simulator thread.
    events_lcm : str or lcm.LCM, optional
        LCM URL or instance for the ``sim_trial_event_t`` side channel.
    events_channel : str, optional (default: config ``lcm.sim_events_channel``)
    """

    def __init__(self, trials, config: DriverConfig | None = None, mode: str = "tcp", host: str | None = None,
                 port: int | None = None, framing: str | None = None, link: str | None = None,
                 options: SimOptions | None = None, on_event: Callable | None = None, events_lcm=None,
                 events_channel: str | None = None) -> None:
        if mode not in MODES:
            raise SimulatorError(f"mode must be one of {MODES}, got {mode!r}")
        self.config = config if config is not None else load_config()
        self.options = options or SimOptions()
        self.options.validate()
        if isinstance(trials, TrialSet):
            set_rate = trials.rate_hz
            trials = trials.trials
        else:
            trials = list(trials)
            set_rate = None
        if not trials:
            raise SimulatorError("no trials to stream")
        for tr in trials:
            if tr.dim != 3:
                raise SimulatorError(f"trial {tr.trial_id} is {tr.dim}-D; the VZ4000 simulator needs 3-D trials")
            if tr.t.shape[0] < 1:
                raise SimulatorError(f"trial {tr.trial_id} is empty")
        self.trials = list(trials)
        self.mode = mode
        self.framing_name = framing or ("astrobee" if mode == "udp" else "ascii")
        if self.framing_name not in ("astrobee", "ascii"):
            raise SimulatorError(f"unknown framing {self.framing_name!r}")
        if self.framing_name == "astrobee" and mode != "udp":
            raise SimulatorError("the astrobee framing is UDP datagrams: use mode 'udp'")
        rate = self.options.rate_hz or set_rate
        if rate is None:
            dts = np.diff(self.trials[0].t)
            rate = 1.0 / float(np.median(dts)) if dts.size else 30.0
        self.rate_hz = float(rate)
        self._marker_specs = self._markers_for(self.trials)
        self.marker_names = [m.name for m in self._marker_specs]
        self._tcm = np.array([m.tcm for m in self._marker_specs])
        self._led = np.array([m.led for m in self._marker_specs])
        fc = self.config.framing
        self._ascii = AsciiLineFraming(extra_token=fc.extra_token, channel_tcm=fc.channel_tcm)
        self._astrobee = AstrobeeFraming(byte_order=fc.byte_order)
        if self.framing_name == "ascii" and self.options.ascii_id_style == "channel" and (
                self._tcm != fc.channel_tcm).any():
            raise SimulatorError(f"ascii_id_style 'channel' needs every marker on TCM {fc.channel_tcm}; "
                                 f"use ascii_id_style='pair'")
        self.host = host or (DEFAULT_UDP_TARGET[0] if mode == "udp" else DEFAULT_TCP_BIND[0])
        self.port = int(port) if port is not None else (DEFAULT_UDP_TARGET[1] if mode == "udp"
                                                        else DEFAULT_TCP_BIND[1])
        self.link = link
        self.pty_path: str | None = None
        self.on_event = on_event
        self.events: list = []
        self.send_log: list = []
        self.frames_sent = 0
        self.frames_lost = 0
        self.frames_corrupted = 0
        self.frames_refused = 0  # pty: frames the line did not take whole (its buffer was full)
        self.repeats_sent = 0
        self.halves_sent = 0
        self.half_log: list = []  # (device_time, previous frame delivered intact) per half-updated frame sent
        self._last_intact = False
        self.current_trial: int | None = None
        self._events_channel = events_channel or self.config.lcm.sim_events_channel
        self._events_lc = None
        if events_lcm is not None:
            if isinstance(events_lcm, str):
                from dmp_recognition.mocap.lcm_io import open_lcm

                self._events_lc = open_lcm(events_lcm)
            else:
                self._events_lc = events_lcm
        self._rng = np.random.default_rng(self.options.seed)
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._udp: socket.socket | None = None
        self._server: socket.socket | None = None
        self._clients: list = []
        self._pty_master: int | None = None
        self._pty_slave: int | None = None
        self._pty_pending = b""
        self._down = False
        self._prev_mm: np.ndarray | None = None
        self._error: BaseException | None = None

    # -- set-up ---------------------------------------------------------------------------------------------
    def _markers_for(self, trials: Sequence[Trial]) -> list:
        try:
            wrist = self.config.wrist
        except ConfigError as exc:
            raise SimulatorError(str(exc)) from exc
        names: list = []
        for tr in trials:
            for name in tr.objects:
                if name not in names:
                    names.append(name)
        specs = [wrist]
        for name in names:
            try:
                spec = self.config.marker_by_name(name)
            except ConfigError:
                raise SimulatorError(f"trial object {name!r} has no configured marker; configured: "
                                     f"{[m.name for m in self.config.markers]}") from None
            specs.append(spec)
        for tr in trials:
            missing = [n for n in names if n not in tr.objects]
            if missing:
                raise SimulatorError(f"trial {tr.trial_id} lacks objects {missing} that other trials have")
        return specs

    @classmethod
    def from_folder(cls, folder, split: str | None = None, limit: int | None = None, **kwargs) -> Vz4000Simulator:
        """Simulator streaming the trials of an on-disk trial folder (optionally one split, first ``limit``)."""
        try:
            ts = read_trials(folder, split=split)
        except TrialFormatError as exc:
            raise SimulatorError(str(exc)) from exc
        if limit is not None:
            ts.trials = ts.trials[:limit]
        return cls(ts, **kwargs)

    # -- events ---------------------------------------------------------------------------------------------
    def _event(self, kind: str, trial_index: int = -1, device_time: float = math.nan, num_frames: int = 0,
               **detail) -> None:
        tr = self.trials[trial_index] if 0 <= trial_index < len(self.trials) else None
        ev = SimEvent(kind=kind, host_time=time.time(), trial_index=trial_index, num_trials=len(self.trials),
                      trial_id=tr.trial_id if tr else "", behaviour=(tr.behaviour or "") if tr else "",
                      object=(tr.object or "") if tr else "", device_time=device_time, num_frames=num_frames,
                      detail=detail)
        self.events.append(ev)
        if self._events_lc is not None and kind in ("start", "end", "done"):
            from dmp_recognition_lcm import sim_trial_event_t

            msg = sim_trial_event_t()
            msg.utime = int(ev.host_time * 1e6)
            msg.event, msg.trial_index, msg.num_trials = kind, trial_index, len(self.trials)
            msg.trial_id, msg.behaviour, msg.object = ev.trial_id, ev.behaviour, ev.object
            msg.device_time, msg.num_frames = float(device_time), int(num_frames)
            self._events_lc.publish(self._events_channel, msg.encode())
        if self.on_event is not None:
            self.on_event(ev)

    # -- outputs --------------------------------------------------------------------------------------------
    def _open_output(self) -> None:
        if self.mode == "udp":
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        elif self.mode == "tcp":
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((self.host, self.port))
            except OSError as exc:
                s.close()
                raise SimulatorError(f"cannot listen on tcp://{self.host}:{self.port}: {exc}") from exc
            s.listen(8)
            s.setblocking(False)
            self._server = s
            self.port = s.getsockname()[1]
            self._event("listening", url=f"tcp://{self.host}:{self.port}", port=self.port)
        else:
            import tty

            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._pty_master, self._pty_slave = master, slave
            self.pty_path = os.ttyname(slave)
            if self.link:
                tmp = f"{self.link}.tmp{os.getpid()}"
                if os.path.lexists(tmp):
                    os.unlink(tmp)
                os.symlink(self.pty_path, tmp)
                os.replace(tmp, self.link)
            self._event("listening", path=self.pty_path, link=self.link or "")

    def _close_output(self) -> None:
        for c in self._clients:
            try:
                c.close()
            except OSError:
                pass
        self._clients = []
        if self._server is not None:
            self._server.close()
            self._server = None
        if self._udp is not None:
            self._udp.close()
            self._udp = None
        for fd in (self._pty_master, self._pty_slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._pty_master = self._pty_slave = None
        self._pty_pending = b""

    def _accept(self) -> None:
        while self._server is not None:
            try:
                c, _ = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            c.setblocking(True)
            c.settimeout(CLIENT_SEND_TIMEOUT_S)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(c)

    def _send(self, data: bytes) -> None:
        if self._down:
            return
        if self.mode == "udp":
            try:
                self._udp.sendto(data, (self.host, self.port))
            except OSError:
                pass
        elif self.mode == "tcp":
            self._accept()
            alive = []
            for c in self._clients:
                try:
                    c.sendall(data)
                    alive.append(c)
                except OSError:
                    c.close()
            self._clients = alive
        else:
            self._write_pty(data)

    def _write_pty(self, data: bytes) -> None:
        """Write one line to the pty without ever splitting it: the rest of a partly taken line is written
        first next time, and a line the full pty cannot take at all is refused whole (counted in
        :attr:`frames_refused`), as a relay with a small output FIFO drops frames."""
        try:
            if self._pty_pending:
                self._pty_pending = self._pty_pending[os.write(self._pty_master, self._pty_pending):]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            return
        if self._pty_pending:
            self.frames_refused += 1
            return
        try:
            n = os.write(self._pty_master, data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            return
        if n == 0:
            self.frames_refused += 1  # refused whole: nothing of it is pending
        else:
            self._pty_pending = data[n:]

    @property
    def clients(self) -> int:
        """Connected TCP clients."""
        return len(self._clients)

    # -- frames ---------------------------------------------------------------------------------------------
    def _timeline(self, one_pass: bool = False):
        o = self.options
        rate = self.rate_hz
        hold = int(round(0.5 * (o.rest_s - o.transition_s) * rate))
        hide = int(round(o.transition_s * rate))
        lead = int(round(0.5 * o.rest_s * rate))
        prev_last = None
        while True:
            for i, tr in enumerate(self.trials):
                frames = resample_trial(tr, rate, self.marker_names)
                if prev_last is None:
                    for _ in range(lead):
                        yield _Frame(frames[0], None)
                else:
                    for _ in range(hold):
                        yield _Frame(prev_last, None)
                    hidden = frames[0].copy()
                    hidden[0] = np.nan
                    for _ in range(hide):
                        yield _Frame(hidden, None)
                    for _ in range(hold):
                        yield _Frame(frames[0], None)
                n = frames.shape[0]
                for k in range(n):
                    yield _Frame(frames[k], i, first=k == 0, last=k == n - 1, num_frames=n)
                prev_last = frames[-1]
            if one_pass or not o.loop or self._stop.is_set():
                break
        for _ in range(lead):
            yield _Frame(prev_last, None)

    def _device_mm(self, world: np.ndarray, in_trial: bool = True) -> np.ndarray:
        mm = self.config.calibration.to_device(world) / self.config.scale_to_m
        if self.options.noise_mm > 0:
            mm = mm + self._rng.normal(0.0, self.options.noise_mm, mm.shape)
        if not in_trial and self.options.rest_noise_mm > 0:
            mm[0] += self._rng.normal(0.0, self.options.rest_noise_mm, 3)
        mm[~np.isfinite(mm).all(axis=1)] = 0.0
        return mm

    def _device_time(self, k: int) -> float:
        t = self.options.device_time_start + k / self.rate_hz
        if self.options.device_time_wrap:
            t = math.fmod(t, self.options.device_time_wrap)
        return t

    def _encode(self, device_time: float, mm: np.ndarray) -> bytes:
        if self.framing_name == "astrobee":
            t = time.time() if self.options.astrobee_time == "host" else device_time
            return self._astrobee.encode(t, self._tcm, self._led, mm)
        return self._ascii.encode(device_time, self._tcm, self._led, mm, id_style=self.options.ascii_id_style,
                                  decimals=self.options.ascii_decimals)

    def _corrupt(self, data: bytes) -> bytes:
        rng = self._rng
        if self.framing_name == "astrobee":
            if rng.random() < 0.5 or len(data) < 16:
                return data[: max(1, len(data) - int(rng.integers(1, 8)))]  # truncated: wrong size
            b = bytearray(data)
            slot = 8 * int(rng.integers(1, len(data) // 8))
            b[slot:slot + 8] = b"\xff" * 8  # NaN
            return bytes(b)
        n = int(rng.integers(3, 12))
        garbage = bytes(rng.choice(np.frombuffer(_GARBAGE, dtype=np.uint8), n).tolist())
        pos = int(rng.integers(0, max(1, len(data) - 1)))
        return data[:pos] + garbage + data[pos:]

    def _half(self, mm: np.ndarray) -> np.ndarray | None:
        if self._prev_mm is None or mm.shape[0] < 2 or self._prev_mm.shape != mm.shape:
            return None
        m = mm.shape[0]
        k = int(self._rng.integers(1, m))  # markers still old: 1 .. m-1
        old = self._rng.choice(m, size=k, replace=False)
        out = mm.copy()
        out[old] = self._prev_mm[old]
        return out

    # -- run ------------------------------------------------------------------------------------------------
    def _sleep_until(self, target: float) -> bool:
        while True:
            left = target - time.perf_counter()
            if left <= 0:
                return True
            if self._stop.is_set():
                return False
            time.sleep(min(left, 0.05))

    def _disconnects(self, now: float) -> None:
        o = self.options
        if o.disconnect_every_s is None:
            return
        if not self._down and now >= self._next_down:
            self._down = True
            self._up_at = now + o.disconnect_for_s
            if self.mode != "udp":
                self._close_output()
            self._event("down")
        elif self._down and now >= self._up_at:
            if self.mode != "udp":
                self._open_output()
            self._down = False
            self._next_down = now + o.disconnect_every_s
            self._event("up")

    def _wait_for_client(self) -> None:
        while self.mode == "tcp" and not self._clients and not self._stop.is_set():
            self._accept()
            time.sleep(0.005)

    def _run(self) -> None:
        o = self.options
        period = 1.0 / (self.rate_hz * o.speed)
        if o.wait_for_client:
            self._wait_for_client()
        t0 = time.perf_counter()
        self._next_down = t0 + (o.disconnect_every_s or 0.0)
        try:
            for k, fr in enumerate(self._timeline()):
                target = t0 + k * period
                if not self._sleep_until(target):
                    break
                self._disconnects(time.perf_counter())
                dev_t = self._device_time(k)
                if fr.first:
                    self.current_trial = fr.trial_index
                    self._event("start", fr.trial_index, dev_t, fr.num_frames)
                mm = self._device_mm(fr.world, in_trial=fr.trial_index is not None)
                self._emit(mm, dev_t, target, period)
                self._prev_mm = mm
                if fr.last:
                    self._event("end", fr.trial_index, dev_t, fr.num_frames)
                    self.current_trial = None
            if not self._stop.is_set():
                self._event("done")
        except BaseException as exc:  # noqa: BLE001 - reported to the owner through .error
            self._error = exc
            raise
        finally:
            self._done.set()

    def _emit(self, mm: np.ndarray, dev_t: float, target: float, period: float) -> None:
        o = self.options
        rng = self._rng
        prev_intact, self._last_intact = self._last_intact, False
        if self._down:
            self.frames_lost += 1
            return
        if o.drop_prob and rng.random() < o.drop_prob:
            self.frames_lost += 1
            return
        if o.half_prob and rng.random() < o.half_prob:
            half = self._half(mm)
            if half is not None:
                self._send(self._encode(dev_t, half))
                self.halves_sent += 1
                self.half_log.append((dev_t, prev_intact))
                self._sleep_until(target + 0.25 * period)
        data = self._encode(dev_t, mm)
        if o.corrupt_prob and rng.random() < o.corrupt_prob:
            self._send(self._corrupt(data))
            self.frames_lost += 1
            self.frames_corrupted += 1
            return
        self._last_intact = True
        if o.record_send_times:
            self.send_log.append((dev_t, time.time(), mm))
        self._send(data)
        self.frames_sent += 1
        if o.repeat_prob and rng.random() < o.repeat_prob:
            self._sleep_until(target + 0.5 * period)
            self._send(data)
            self.repeats_sent += 1

    def start(self) -> Vz4000Simulator:
        """Open the output (bind the TCP server / create the pty) and stream in a background thread."""
        if self._thread is not None:
            raise SimulatorError("simulator already started")
        self._open_output()
        self._thread = threading.Thread(target=self._run, name="vz4000-sim", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        """Open the output and stream in the calling thread until done or :meth:`stop`."""
        self._open_output()
        try:
            self._run()
        finally:
            self._close_output()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop streaming and close the output (TCP server and clients, pty, UDP socket)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
        self._close_output()
        if self.link and os.path.islink(self.link):
            try:
                if self.pty_path is None or os.readlink(self.link) == self.pty_path:
                    os.unlink(self.link)
            except OSError:
                pass

    def wait_done(self, timeout_s: float | None = None) -> bool:
        """Wait until every trial was streamed (or the simulator stopped); True if so."""
        return self._done.wait(timeout_s)

    @property
    def done(self) -> bool:
        """True once streaming has ended."""
        return self._done.is_set()

    @property
    def error(self) -> BaseException | None:
        """Exception that ended the streaming thread, if any."""
        return self._error

    def planned_frames(self) -> list:
        """The timeline without faults or noise: ``(k, device_time, world (M, 3) m, trial_index or None)`` per
        frame k (one pass over the trials; rest frames without their rest noise)."""
        frames = self._timeline(one_pass=True)
        return [(k, self._device_time(k), fr.world, fr.trial_index) for k, fr in enumerate(frames)]

    def expected_world(self) -> list:
        """Per trial, the world positions (m) it streams: arrays of shape (n, M, 3), markers :attr:`marker_names`."""
        return [resample_trial(tr, self.rate_hz, self.marker_names) for tr in self.trials]

    def __enter__(self) -> Vz4000Simulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# -------------------------------------------------------------------------------------------------------------
# command line
# -------------------------------------------------------------------------------------------------------------
def _port(text: str) -> int:
    """argparse type: a port number 0..65535."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``scripts/vz4000_sim``."""
    p = argparse.ArgumentParser(
        prog="vz4000_sim",
        description="VZ4000 device simulator: streams trials (on-disk trial format) as a VZ4000 relay would "
                    "(Astrobee UDP datagrams, KU ASCII TCP server, or a pseudo-terminal serial line).")
    p.add_argument("trials", nargs="?", default=None,
                   help="trial folder (manifest.json + trials/); omit with --synthetic")
    p.add_argument("--synthetic", type=int, default=None, metavar="N",
                   help="stream N generated trials per class (dmp_recognition.testing.synthetic) instead")
    p.add_argument("--split", default=None, help="only trials of this split (train / test)")
    p.add_argument("--limit", type=int, default=None, help="only the first N trials")
    p.add_argument("--config", default=None, help="driver YAML (markers, calibration; default config/vz4000.yaml)")
    p.add_argument("--mode", choices=MODES, default="tcp", help="udp, tcp (server) or pty (serial line)")
    p.add_argument("--framing", choices=("astrobee", "ascii"), default=None,
                   help="default: astrobee for udp, ascii otherwise")
    p.add_argument("--host", default=None, help="UDP target / TCP bind host (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=None, help="UDP target port (9090) / TCP port (12345; 0 = free)")
    p.add_argument("--link", default=None, help="pty mode: keep this symlink pointing at the slave device")
    p.add_argument("--rate", type=float, default=None, help="frame rate, Hz (default: the trial set's)")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    p.add_argument("--noise-mm", type=float, default=0.0, help="white noise on device coordinates, mm")
    p.add_argument("--rest-noise-mm", type=float, default=0.3,
                   help="white noise on the wrist in the simulator's own rest frames, mm")
    p.add_argument("--drop-prob", type=float, default=0.0, help="probability that a frame is not sent")
    p.add_argument("--repeat-prob", type=float, default=0.0, help="probability that a frame is sent twice")
    p.add_argument("--half-prob", type=float, default=0.0, help="probability of a half-updated frame first")
    p.add_argument("--corrupt-prob", type=float, default=0.0, help="probability that a frame's bytes are damaged")
    p.add_argument("--disconnect-every", type=float, default=None, help="seconds between disconnects")
    p.add_argument("--disconnect-for", type=float, default=1.0, help="seconds each disconnect lasts")
    p.add_argument("--rest", type=float, default=1.0, help="rest between trials, s")
    p.add_argument("--transition", type=float, default=0.2, help="wrist hidden between trials, s")
    p.add_argument("--loop", action="store_true", help="start again after the last trial")
    p.add_argument("--wait-for-client", action="store_true", help="tcp: start streaming when a client connects")
    p.add_argument("--seed", type=int, default=0, help="seed of the faults and noise")
    p.add_argument("--device-time-wrap", type=float, default=None, help="send device time modulo this (s)")
    p.add_argument("--ascii-ids", choices=ID_STYLES, default="channel", help="Channel<N> or <tcm>:<led> ids")
    p.add_argument("--events-lcm-url", default=None,
                   help="publish sim_trial_event_t on this LCM URL (channel --events-channel)")
    p.add_argument("--events-channel", default=None, help="LCM channel of the trial events")
    p.add_argument("--events-jsonl", default=None, help="write events as JSON lines to this file ('-': stdout)")
    return p


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/vz4000_sim``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        cfg = load_config(args.config)
        if args.synthetic is not None:
            from dmp_recognition.testing.synthetic import synthetic_trials

            ts = synthetic_trials(n_per_class=args.synthetic, rate_hz=args.rate or 30.0, seed=args.seed)
        elif args.trials is None:
            raise SimulatorError("give a trial folder or --synthetic N")
        else:
            ts = read_trials(args.trials, split=args.split)
        if args.limit is not None:
            ts.trials = ts.trials[: args.limit]
        opts = SimOptions(rate_hz=args.rate, speed=args.speed, noise_mm=args.noise_mm,
                          rest_noise_mm=args.rest_noise_mm, drop_prob=args.drop_prob,
                          repeat_prob=args.repeat_prob, half_prob=args.half_prob, corrupt_prob=args.corrupt_prob,
                          disconnect_every_s=args.disconnect_every, disconnect_for_s=args.disconnect_for,
                          rest_s=args.rest, transition_s=args.transition, loop=args.loop, seed=args.seed,
                          device_time_wrap=args.device_time_wrap, ascii_id_style=args.ascii_ids,
                          wait_for_client=args.wait_for_client)
        out = None
        if args.events_jsonl == "-":
            out = sys.stdout
        elif args.events_jsonl:
            out = open(args.events_jsonl, "w", encoding="utf-8")  # noqa: SIM115 - closed below

        def on_event(ev: SimEvent) -> None:
            if out is not None:
                out.write(ev.to_json() + "\n")
                out.flush()
            if out is not sys.stdout:
                if ev.kind == "listening":
                    print(f"[vz4000_sim] listening on {ev.detail.get('url') or ev.detail.get('path')}", flush=True)
                elif ev.kind in ("start", "done", "down", "up"):
                    what = f"trial {ev.trial_index + 1}/{ev.num_trials} {ev.trial_id}" if ev.kind == "start" else ""
                    print(f"[vz4000_sim] {ev.kind} {what}".rstrip(), flush=True)

        sim = Vz4000Simulator(ts, config=cfg, mode=args.mode, host=args.host, port=args.port,
                              framing=args.framing, link=args.link, options=opts, on_event=on_event,
                              events_lcm=args.events_lcm_url, events_channel=args.events_channel)
    except (ConfigError, SimulatorError, TrialFormatError, LcmOpenError) as exc:
        print(f"vz4000_sim: error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def _on_signal(signum, _frame):
        stop.set()
        sim.stop(timeout_s=0.5)

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    if args.mode == "udp" and out is not sys.stdout:
        print(f"[vz4000_sim] sending {sim.framing_name} datagrams to udp://{sim.host}:{sim.port}", flush=True)
    try:
        sim.start()
        while not sim.wait_done(0.2):
            if stop.is_set():
                break
    except SimulatorError as exc:
        print(f"vz4000_sim: error: {exc}", file=sys.stderr)
        return 2
    finally:
        sim.stop(timeout_s=1.0)
        if out is not None and out is not sys.stdout:
            out.close()
    return 0
