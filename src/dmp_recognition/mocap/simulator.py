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

Modules: :mod:`.sim_timeline` (what is streamed), :mod:`.sim_faults` (noise and faults),
:mod:`.sim_servers` (UDP sender, TCP server, pty); this module ties them to the clock and the events.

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
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from dmp_recognition.datasets.trials import TrialFormatError, read_trials
from dmp_recognition.mocap.config import DriverConfig, load_config
from dmp_recognition.mocap.errors import ConfigError, LcmOpenError, SimulatorError
from dmp_recognition.mocap.framing import ID_STYLES, AsciiLineFraming, AstrobeeFraming
from dmp_recognition.mocap.sim_faults import FaultInjector, Outages
from dmp_recognition.mocap.sim_servers import PtyOutput, TcpServerOutput, UdpOutput
from dmp_recognition.mocap.sim_timeline import (
    Timeline,
    TimelineFrame,
    checked_trials,
    markers_for,
    resample_trial,
    stream_rate,
)

MODES = ("udp", "tcp", "pty")
DEFAULT_UDP_TARGET = ("127.0.0.1", 9090)
DEFAULT_TCP_BIND = ("127.0.0.1", 12345)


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
    keep_link_while_down : bool (default: False)
        pty mode: leave the link pointing at the removed pty during an outage, as a hand-made symbolic link
        does; by default it is removed until the next pty exists, as udev removes a ``/dev/serial/by-id`` link
        when the adapter goes (the freed ``/dev/pts/N`` name may meanwhile go to another program's pty).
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
    keep_link_while_down: bool = False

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

    def __init__(
        self,
        trials,
        config: DriverConfig | None = None,
        mode: str = "tcp",
        host: str | None = None,
        port: int | None = None,
        framing: str | None = None,
        link: str | None = None,
        options: SimOptions | None = None,
        on_event: Callable | None = None,
        events_lcm=None,
        events_channel: str | None = None,
    ) -> None:
        if mode not in MODES:
            raise SimulatorError(f"mode must be one of {MODES}, got {mode!r}")
        self.config = config if config is not None else load_config()
        self.options = options or SimOptions()
        self.options.validate()
        self.trials, set_rate = checked_trials(trials)
        self.mode = mode
        self.framing_name = self._framing_for(framing)
        self.rate_hz = stream_rate(self.trials, self.options.rate_hz, set_rate)
        specs = markers_for(self.config, self.trials)
        self.marker_names = [m.name for m in specs]
        self._tcm = np.array([m.tcm for m in specs])
        self._led = np.array([m.led for m in specs])
        self._encoder = self._make_encoder()
        default = DEFAULT_UDP_TARGET if mode == "udp" else DEFAULT_TCP_BIND
        self.host = host or default[0]
        self._output = self._make_output(self.host, default[1] if port is None else int(port), link)
        self.link = link
        self.on_event = on_event
        self.events: list = []
        self.send_log: list = []
        self.frames_sent = self.frames_lost = self.frames_corrupted = 0
        self.frames_refused = 0  # pty: frames the line did not take whole (its buffer was full)
        self.repeats_sent = self.halves_sent = 0
        self.half_log: list = []  # (device_time, previous frame delivered intact) per half-updated frame sent
        self._last_intact = False
        self.current_trial: int | None = None
        self._events_channel = events_channel or self.config.lcm.sim_events_channel
        self._events_lc = self._events_lcm(events_lcm)
        self._faults = FaultInjector(self.options)
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._outages: Outages | None = None
        self._prev_mm: np.ndarray | None = None
        self._error: BaseException | None = None
        o = self.options
        self._timeline = Timeline(
            self.trials,
            self.marker_names,
            self.rate_hz,
            o.rest_s,
            o.transition_s,
            o.loop,
            o.device_time_start,
            o.device_time_wrap,
            stopped=self._stop.is_set,
        )

    # -- set-up ---------------------------------------------------------------------------------------------
    def _framing_for(self, framing: str | None) -> str:
        name = framing or ("astrobee" if self.mode == "udp" else "ascii")
        if name not in ("astrobee", "ascii"):
            raise SimulatorError(f"unknown framing {name!r}")
        if name == "astrobee" and self.mode != "udp":
            raise SimulatorError("the astrobee framing is UDP datagrams: use mode 'udp'")
        return name

    def _make_encoder(self):
        fc = self.config.framing
        if self.framing_name == "astrobee":
            return AstrobeeFraming(byte_order=fc.byte_order)
        if self.options.ascii_id_style == "channel" and (self._tcm != fc.channel_tcm).any():
            raise SimulatorError(
                f"ascii_id_style 'channel' needs every marker on TCM {fc.channel_tcm}; use ascii_id_style='pair'"
            )
        return AsciiLineFraming(extra_token=fc.extra_token, channel_tcm=fc.channel_tcm)

    def _make_output(self, host: str, port: int, link: str | None):
        if self.mode == "udp":
            return UdpOutput(host, port)
        if self.mode == "tcp":
            return TcpServerOutput(host, port)
        return PtyOutput(link)

    @staticmethod
    def _events_lcm(events_lcm):
        if isinstance(events_lcm, str):
            from dmp_recognition.mocap.lcm_io import open_lcm

            return open_lcm(events_lcm)
        return events_lcm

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

    # -- state ----------------------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        """UDP target port, or the TCP server's port (the bound one after :meth:`start`); 0 for a pty."""
        return getattr(self._output, "port", 0)

    @property
    def pty_path(self) -> str | None:
        """pty mode: the current slave device (None before :meth:`start`)."""
        return getattr(self._output, "path", None)

    @property
    def clients(self) -> int:
        """Connected TCP clients."""
        return len(getattr(self._output, "clients", []))

    @property
    def down(self) -> bool:
        """True during a simulated outage."""
        return self._outages is not None and self._outages.down

    # -- events ---------------------------------------------------------------------------------------------
    def _event(
        self, kind: str, trial_index: int = -1, device_time: float = math.nan, num_frames: int = 0, **detail
    ) -> None:
        tr = self.trials[trial_index] if 0 <= trial_index < len(self.trials) else None
        ev = SimEvent(
            kind=kind,
            host_time=time.time(),
            trial_index=trial_index,
            num_trials=len(self.trials),
            trial_id=tr.trial_id if tr else "",
            behaviour=(tr.behaviour or "") if tr else "",
            object=(tr.object or "") if tr else "",
            device_time=device_time,
            num_frames=num_frames,
            detail=detail,
        )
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
        detail = self._output.open()
        if detail is not None:
            self._event("listening", **detail)

    def _close_output(self) -> None:
        self._output.close()

    def _send(self, data: bytes) -> None:
        if self.down:
            return
        if not self._output.send(data) and self.mode == "pty":
            self.frames_refused += 1

    # -- frames ---------------------------------------------------------------------------------------------
    def _device_mm(self, world: np.ndarray, in_trial: bool = True) -> np.ndarray:
        mm = self.config.calibration.to_device(world) / self.config.scale_to_m
        return self._faults.noisy(mm, in_trial)

    def _device_time(self, k: int) -> float:
        return self._timeline.device_time(k)

    def _encode(self, device_time: float, mm: np.ndarray) -> bytes:
        if self.framing_name == "astrobee":
            t = time.time() if self.options.astrobee_time == "host" else device_time
            return self._encoder.encode(t, self._tcm, self._led, mm)
        return self._encoder.encode(
            device_time,
            self._tcm,
            self._led,
            mm,
            id_style=self.options.ascii_id_style,
            decimals=self.options.ascii_decimals,
        )

    # -- run ------------------------------------------------------------------------------------------------
    def _sleep_until(self, target: float) -> bool:
        while True:
            left = target - time.perf_counter()
            if left <= 0:
                return True
            if self._stop.is_set():
                return False
            time.sleep(min(left, 0.05))

    def _disconnects(self, outages: Outages, now: float) -> None:
        change = outages.update(now)
        if change is None:
            return
        if self.mode != "udp":
            self._close_output() if change == "down" else self._open_output()
        if change == "down" and isinstance(self._output, PtyOutput) and not self.options.keep_link_while_down:
            self._output.remove_link()
        self._event(change)

    def _wait_for_client(self) -> None:
        while self.mode == "tcp" and not self.clients and not self._stop.is_set():
            self._output.accept()
            time.sleep(0.005)

    def _run(self) -> None:
        o = self.options
        period = 1.0 / (self.rate_hz * o.speed)
        if o.wait_for_client:
            self._wait_for_client()
        t0 = time.perf_counter()
        self._outages = outages = Outages(o.disconnect_every_s, o.disconnect_for_s, t0)
        try:
            for k, fr in enumerate(self._timeline.frames()):
                target = t0 + k * period
                if not self._sleep_until(target):
                    break
                self._disconnects(outages, time.perf_counter())
                self._step(k, fr, target, period)
            if not self._stop.is_set():
                self._event("done")
        except BaseException as exc:  # noqa: BLE001 - reported to the owner through .error
            self._error = exc
            raise
        finally:
            self._done.set()

    def _step(self, k: int, fr: TimelineFrame, target: float, period: float) -> None:
        dev_t = self._device_time(k)
        trial = -1 if fr.trial_index is None else fr.trial_index  # first and last frames belong to a trial
        if fr.first:
            self.current_trial = fr.trial_index
            self._event("start", trial, dev_t, fr.num_frames)
        mm = self._device_mm(fr.world, in_trial=fr.trial_index is not None)
        self._emit(mm, dev_t, target, period)
        self._prev_mm = mm
        if fr.last:
            self._event("end", trial, dev_t, fr.num_frames)
            self.current_trial = None

    def _emit(self, mm: np.ndarray, dev_t: float, target: float, period: float) -> None:
        o, faults = self.options, self._faults
        prev_intact, self._last_intact = self._last_intact, False
        if self.down or faults.happens(o.drop_prob):
            self.frames_lost += 1
            return
        if faults.happens(o.half_prob):
            half = faults.half(mm, self._prev_mm)
            if half is not None:
                self._send(self._encode(dev_t, half))
                self.halves_sent += 1
                self.half_log.append((dev_t, prev_intact))
                self._sleep_until(target + 0.25 * period)
        data = self._encode(dev_t, mm)
        if faults.happens(o.corrupt_prob):
            self._send(faults.corrupt(data, self.framing_name))
            self.frames_lost += 1
            self.frames_corrupted += 1
            return
        self._last_intact = True
        if o.record_send_times:
            self.send_log.append((dev_t, time.time(), mm))
        self._send(data)
        self.frames_sent += 1
        if faults.happens(o.repeat_prob):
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
        if isinstance(self._output, PtyOutput):
            self._output.remove_link()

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
        return [
            (k, self._device_time(k), fr.world, fr.trial_index)
            for k, fr in enumerate(self._timeline.frames(one_pass=True))
        ]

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
        "(Astrobee UDP datagrams, KU ASCII TCP server, or a pseudo-terminal serial line).",
    )
    p.add_argument(
        "trials", nargs="?", default=None, help="trial folder (manifest.json + trials/); omit with --synthetic"
    )
    p.add_argument(
        "--synthetic",
        type=int,
        default=None,
        metavar="N",
        help="stream N generated trials per class (dmp_recognition.testing.synthetic) instead",
    )
    p.add_argument("--split", default=None, help="only trials of this split (train / test)")
    p.add_argument("--limit", type=int, default=None, help="only the first N trials")
    p.add_argument("--config", default=None, help="driver YAML (markers, calibration; default config/vz4000.yaml)")
    p.add_argument("--mode", choices=MODES, default="tcp", help="udp, tcp (server) or pty (serial line)")
    p.add_argument(
        "--framing", choices=("astrobee", "ascii"), default=None, help="default: astrobee for udp, ascii otherwise"
    )
    p.add_argument("--host", default=None, help="UDP target / TCP bind host (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=None, help="UDP target port (9090) / TCP port (12345; 0 = free)")
    p.add_argument("--link", default=None, help="pty mode: keep this symlink pointing at the slave device")
    p.add_argument("--rate", type=float, default=None, help="frame rate, Hz (default: the trial set's)")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    p.add_argument("--noise-mm", type=float, default=0.0, help="white noise on device coordinates, mm")
    p.add_argument(
        "--rest-noise-mm",
        type=float,
        default=0.3,
        help="white noise on the wrist in the simulator's own rest frames, mm",
    )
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
    p.add_argument(
        "--events-lcm-url", default=None, help="publish sim_trial_event_t on this LCM URL (channel --events-channel)"
    )
    p.add_argument("--events-channel", default=None, help="LCM channel of the trial events")
    p.add_argument("--events-jsonl", default=None, help="write events as JSON lines to this file ('-': stdout)")
    return p


def _trial_set(args: argparse.Namespace):
    """The trials the command line asks for (folder or --synthetic, --split, --limit)."""
    if args.synthetic is not None:
        from dmp_recognition.testing.synthetic import synthetic_trials

        ts = synthetic_trials(n_per_class=args.synthetic, rate_hz=args.rate or 30.0, seed=args.seed)
    elif args.trials is None:
        raise SimulatorError("give a trial folder or --synthetic N")
    else:
        ts = read_trials(args.trials, split=args.split)
    if args.limit is not None:
        ts.trials = ts.trials[: args.limit]
    return ts


def _options(args: argparse.Namespace) -> SimOptions:
    """:class:`SimOptions` of the command line."""
    return SimOptions(
        rate_hz=args.rate,
        speed=args.speed,
        noise_mm=args.noise_mm,
        rest_noise_mm=args.rest_noise_mm,
        drop_prob=args.drop_prob,
        repeat_prob=args.repeat_prob,
        half_prob=args.half_prob,
        corrupt_prob=args.corrupt_prob,
        disconnect_every_s=args.disconnect_every,
        disconnect_for_s=args.disconnect_for,
        rest_s=args.rest,
        transition_s=args.transition,
        loop=args.loop,
        seed=args.seed,
        device_time_wrap=args.device_time_wrap,
        ascii_id_style=args.ascii_ids,
        wait_for_client=args.wait_for_client,
    )


def _event_printer(out) -> Callable:
    """``on_event`` of the command line: JSON lines to ``out`` (if any), progress lines to stdout otherwise."""

    def on_event(ev: SimEvent) -> None:
        if out is not None:
            out.write(ev.to_json() + "\n")
            out.flush()
        if out is sys.stdout:
            return
        if ev.kind == "listening":
            print(f"[vz4000_sim] listening on {ev.detail.get('url') or ev.detail.get('path')}", flush=True)
        elif ev.kind in ("start", "done", "down", "up"):
            what = f"trial {ev.trial_index + 1}/{ev.num_trials} {ev.trial_id}" if ev.kind == "start" else ""
            print(f"[vz4000_sim] {ev.kind} {what}".rstrip(), flush=True)

    return on_event


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/vz4000_sim``; returns the exit code (2: bad options, trials or configuration)."""
    args = build_parser().parse_args(argv)
    out = None
    try:
        cfg = load_config(args.config)
        ts = _trial_set(args)
        opts = _options(args)
        if args.events_jsonl == "-":
            out = sys.stdout
        elif args.events_jsonl:
            out = open(args.events_jsonl, "w", encoding="utf-8")  # noqa: SIM115 - closed below
        sim = Vz4000Simulator(
            ts,
            config=cfg,
            mode=args.mode,
            host=args.host,
            port=args.port,
            framing=args.framing,
            link=args.link,
            options=opts,
            on_event=_event_printer(out),
            events_lcm=args.events_lcm_url,
            events_channel=args.events_channel,
        )
    except (ConfigError, SimulatorError, TrialFormatError, LcmOpenError, OSError) as exc:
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
        while not sim.wait_done(0.2) and not stop.is_set():
            pass
    except SimulatorError as exc:
        print(f"vz4000_sim: error: {exc}", file=sys.stderr)
        return 2
    finally:
        sim.stop(timeout_s=1.0)
        if out is not None and out is not sys.stdout:
            out.close()
    return 0
