"""The VZ4000 driver process: transport -> framing -> processing -> LCM, with reconnection and status.

:class:`Vz4000Driver` runs in the calling thread (:meth:`~Vz4000Driver.run`) or in a background thread
(:meth:`~Vz4000Driver.start` / :meth:`~Vz4000Driver.stop`). It publishes every processed frame as
``dmp_recognition_lcm.marker_frame_t`` on ``lcm.frames_channel`` and a ``driver_status_t`` at
``lcm.status_rate_hz`` (1 Hz) on ``lcm.status_channel``, prints a status line on stdout every
``status.stdout_interval_s`` seconds (0 disables), and reopens a lost transport after capped exponential
back-off delays. ``main`` is the command line of ``scripts/vz4000_driver``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable

import yaml

from dmp_recognition import schema
from dmp_recognition.mocap import diagnosis
from dmp_recognition.mocap.config import DriverConfig, load_config, parse_source_url
from dmp_recognition.mocap.errors import ConfigError, LcmOpenError, TransportError
from dmp_recognition.mocap.lcm_io import lcm_publish_error, open_lcm, to_lcm
from dmp_recognition.mocap.processing import FrameProcessor, MarkerFrame
from dmp_recognition.mocap.transports import Backoff, make_transport
from dmp_recognition.rate_meter import RateMeter
from dmp_recognition_lcm import driver_status_t

STATE_NAMES = {
    driver_status_t.STATE_DISCONNECTED: "disconnected",
    driver_status_t.STATE_CONNECTING: "connecting",
    driver_status_t.STATE_CONNECTED: "connected",
}
WAIT_SLICE_S = 0.05  # longest wait for input, so status keeps its rate
EXIT_CONFIG = 2
EXIT_LCM = 3
INT64_MAX = (1 << 63) - 1


def _int64(value) -> int:
    """``value`` as an int clamped to the int64 range of the LCM counters (a counter never ends the driver)."""
    return max(-INT64_MAX - 1, min(INT64_MAX, int(value)))


def _or_minus_one(seconds: float | None) -> float:
    """``seconds`` as a float, -1 for None (the status convention for "never")."""
    return -1.0 if seconds is None else float(seconds)


class InputQueue:
    """Bounded hand-off of received bytes from the reader thread to the processing thread.

    Items are ``(kind, data, host_time_s)``: ``DATA`` (bytes as read, one datagram for UDP), ``CONNECTED`` (a
    new stream starts) and ``GAP`` (bytes were dropped just before). When more than ``max_bytes`` bytes wait,
    new data are dropped and counted in :attr:`overflowed_bytes`; a ``GAP`` item then marks the place.

    Parameters
    ----------
    max_bytes : int
        Largest number of bytes waiting (bytes).
    """

    DATA, CONNECTED, GAP = "data", "connected", "gap"

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        self.overflowed_bytes = 0
        self._items: deque = deque()
        self._bytes = 0
        self._gap = False
        self._cond = threading.Condition()

    def put(self, kind: str, data: bytes = b"", host_time_s: float = 0.0) -> bool:
        """Queue one item; False (and counted) when data did not fit."""
        with self._cond:
            if kind == self.DATA:
                if self._bytes + len(data) > self.max_bytes:
                    self.overflowed_bytes += len(data)
                    self._gap = True
                    return False
                if self._gap:
                    self._items.append((self.GAP, b"", host_time_s))
                    self._gap = False
            else:
                self._gap = False
            self._items.append((kind, data, host_time_s))
            self._bytes += len(data)
            self._cond.notify()
            return True

    def get(self, timeout_s: float) -> list:
        """Every waiting item (oldest first), waiting up to ``timeout_s`` seconds for one."""
        with self._cond:
            if not self._items and timeout_s > 0:
                self._cond.wait(timeout_s)
            items = list(self._items)
            self._items.clear()
            self._bytes = 0
            return items

    @property
    def waiting_bytes(self) -> int:
        """Bytes queued and not yet processed."""
        return self._bytes


def print_stdout(text: str) -> None:
    """Print one line to stdout and flush (the default status sink)."""
    print(text, flush=True)


class Vz4000Driver:
    """VZ4000 driver.

    Parameters
    ----------
    config : DriverConfig
        Configuration (transport, framing, markers, calibration, hygiene, LCM, status).
    lcm_instance : lcm.LCM, optional
        Publish through this instance instead of opening ``config.lcm.url``.
    print_fn : callable, optional (default: print to stdout, flushed)
        Where status lines and connection messages go; None silences them.
    on_frame : callable, optional
        ``on_frame(MarkerFrame)`` called for every published frame (in the driver thread).

    Raises
    ------
    LcmOpenError
        LCM cannot open ``config.lcm.url``.
    """

    def __init__(
        self,
        config: DriverConfig,
        lcm_instance=None,
        print_fn: Callable | None = print_stdout,
        on_frame: Callable | None = None,
    ) -> None:
        self.config = config
        self.framing = config.framing.make()
        if self.framing.datagram_only and config.transport.kind != "udp":
            raise ConfigError("framing.kind", f"{self.framing.name} needs the udp transport")
        self.processor = FrameProcessor(config)
        self.transport = make_transport(config.transport)
        self.lc = lcm_instance if lcm_instance is not None else open_lcm(config.lcm.url)
        self._print = print_fn
        self.on_frame = on_frame
        self.state = driver_status_t.STATE_DISCONNECTED
        self.reconnects = 0
        self.internal_errors = 0
        self.last_error = ""
        self._opened_once = False
        self._open = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        window = max(1.0, 1.0 / config.lcm.status_rate_hz)
        self._parsed_rate = RateMeter(window)  # device frames decoded
        self._published_rate = RateMeter(window)  # frames published
        self._input = InputQueue(config.transport.buffer_bytes)
        self._reported_error = ""
        self._rejected_sample = b""
        self._started = time.monotonic()
        self._diag_before: diagnosis.Snapshot | None = None
        self._next_status = float("inf")  # monotonic time (s) of the next status message and stdout line (set by run)
        self._next_print = float("inf")
        self.level, self.diagnosis = diagnosis.LEVEL_WARN, "starting"

    # -- status ---------------------------------------------------------------------------------------------
    @property
    def source(self) -> str:
        """Transport URL and framing name."""
        return f"{self.transport.describe()} {self.framing.name}"

    def counters(self) -> dict:
        """All counters (totals) as a dict."""
        fs, ps = self.framing.stats, self.processor.stats
        return {
            "frames_parsed": fs.frames,
            "frames_published": ps.published,
            "frames_repeated": ps.repeated,
            "frames_half_updated": ps.half_updated,
            "frames_dropped": ps.dropped,
            "parse_errors": fs.errors,
            "bytes_discarded": fs.bytes_discarded,
            "jump_rejections": ps.jump_rejections,
            "time_wraps": ps.time_wraps,
            "reconnects": self.reconnects,
            "time_rejections": ps.time_rejections,
            "time_resets": ps.time_resets,
            "internal_errors": self.internal_errors,
            "bytes_overflowed": self._input.overflowed_bytes,
        }

    def status_message(self) -> driver_status_t:
        """Current ``driver_status_t`` (rates over the last max(1 s, status period))."""
        c = self.counters()
        since = self._published_rate.seconds_since_last()  # -1 before the first frame
        msg = driver_status_t()
        msg.utime = int(time.time() * 1e6)
        msg.source = self.source
        msg.connection_state = self.state
        msg.last_error = self.last_error or self.framing.stats.last_error
        msg.expected_rate_hz = float(self.config.expected_rate_hz)
        msg.input_rate_hz = float(self._parsed_rate.rate())
        msg.publish_rate_hz = float(self._published_rate.rate())
        msg.seconds_since_last_frame = _or_minus_one(since)
        for k, v in c.items():
            setattr(msg, k, _int64(v))
        msg.level, msg.diagnosis = int(self.level), self.diagnosis
        return msg

    def snapshot(self) -> diagnosis.Snapshot:
        """The driver's state for :func:`dmp_recognition.mocap.diagnosis.diagnose`."""
        p = self.processor
        markers = [
            (m.name, m.tcm, m.led, int(p.marker_present[i]), int(p.marker_visible[i]))
            for i, m in enumerate(self.config.markers)
        ]
        return diagnosis.Snapshot(
            time_s=time.monotonic(),
            connected=self.state == driver_status_t.STATE_CONNECTED,
            source=self.source,
            transport_kind=self.config.transport.kind,
            framing=self.framing.name,
            counters=self.counters(),
            last_error=self.last_error or self.framing.stats.last_error,
            seconds_since_last_frame=_or_minus_one(self._published_rate.seconds_since_last()),
            expected_rate_hz=float(self.config.expected_rate_hz),
            device_rate_hz=p.device_rate_hz,
            markers=markers,
            unconfigured_ids=list(p.unconfigured_ids),
            rejected_sample=self._rejected_sample,
            error_kinds=dict(self.framing.stats.error_kinds),
        )

    def update_diagnosis(self) -> tuple[int, str]:
        """Re-assess :attr:`level` / :attr:`diagnosis` (rates over the time since the last call); returns them."""
        snap = self.snapshot()
        self.level, self.diagnosis = diagnosis.diagnose(snap, self._diag_before, self._started)
        self._diag_before = snap
        return self.level, self.diagnosis

    def status_line(self) -> str:
        """One-line status for stdout."""
        m = self.status_message()
        ago = "never" if m.seconds_since_last_frame < 0 else f"{m.seconds_since_last_frame:.2f} s ago"
        return (
            f"[vz4000] {m.source} {STATE_NAMES[m.connection_state]} | in {m.input_rate_hz:.1f} Hz "
            f"out {m.publish_rate_hz:.1f} Hz (expected {m.expected_rate_hz:g}) | published {m.frames_published}"
            f" repeats {m.frames_repeated} half-updated {m.frames_half_updated} dropped {m.frames_dropped} | "
            f"parse errors {m.parse_errors} ({m.bytes_discarded} B discarded) | jumps {m.jump_rejections} "
            f"wraps {m.time_wraps} reconnects {m.reconnects} | last frame {ago}"
            + (f" | {diagnosis.LEVEL_NAMES[m.level]}: {m.diagnosis}" if m.level else "")
        )

    def _say(self, text: str) -> None:
        if self._print is not None:
            self._print(text)

    # -- loop -----------------------------------------------------------------------------------------------
    def _publish(self, frame: MarkerFrame) -> None:
        self.lc.publish(self.config.lcm.frames_channel, to_lcm(frame).encode())
        self._published_rate.tick()
        if self.on_frame is not None:
            self.on_frame(frame)

    def handle_bytes(self, data: bytes, host_time_s: float | None = None) -> int:
        """Feed received bytes (one datagram for UDP) through framing and processing; returns frames published."""
        t = time.time() if host_time_s is None else host_time_s
        errors = self.framing.stats.errors
        raws = self.framing.feed_datagram(data) if self.transport.datagram else self.framing.feed(data)
        if self.framing.stats.errors != errors:
            self._rejected_sample = bytes(data[:512])
        self._parsed_rate.tick(len(raws))
        n = 0
        for raw in raws:
            try:
                frame = self.processor.process(raw, t)
                if frame is not None:
                    self._publish(frame)
                    n += 1
            except Exception as exc:  # noqa: BLE001 - one bad frame must never end the driver; counted, reported
                self.internal_errors += 1
                self.last_error = f"internal error on a frame: {type(exc).__name__}: {exc}"
        return n

    def _periodic(self, now: float) -> None:
        if now >= self._next_status:
            self.update_diagnosis()
            try:
                self.lc.publish(self.config.lcm.status_channel, self.status_message().encode())
            except (OSError, RuntimeError, ValueError) as exc:  # e.g. the multicast route went away
                self.internal_errors += 1
                self.last_error = lcm_publish_error(self.config.lcm.url, exc)
            period = 1.0 / self.config.lcm.status_rate_hz
            self._next_status = max(self._next_status + period, now + 0.5 * period)
        iv = self.config.stdout_interval_s
        if iv > 0 and now >= self._next_print:
            self._say(self.status_line())
            self._next_print = max(self._next_print + iv, now + 0.5 * iv)

    def _lost(self, exc: Exception) -> None:
        self.last_error = str(exc)
        self.transport.close()
        self._open = False
        self.state = driver_status_t.STATE_DISCONNECTED
        if str(exc) != self._reported_error:
            self._say(f"[vz4000] {exc}; reconnecting")
            self._reported_error = str(exc)

    def _connect(self) -> bool:
        """Open the transport once (reader thread); True when open."""
        self.state = driver_status_t.STATE_CONNECTING
        try:
            self.transport.open()
        except TransportError as exc:
            self._lost(exc)
            return False
        self._open = True
        self.state = driver_status_t.STATE_CONNECTED
        self._input.put(InputQueue.CONNECTED)
        if self._opened_once:
            self.reconnects += 1
        self._opened_once = True
        self._reported_error = ""
        self._say(f"[vz4000] connected: {self.source}")
        return True

    def _read_loop(self, stop: threading.Event) -> None:
        """Reader thread: owns the transport (open, read, reconnect with back-off) and only hands bytes over.

        It does nothing else, so it is back in ``select`` at once: the kernel's small serial / pty buffer
        (4 to 16 kB, 0.05 to 0.2 s at 1 kHz) never fills while the processing thread is busy or descheduled.
        """
        tc = self.config.transport
        backoff = Backoff.from_config(tc.reconnect)
        try:
            while not stop.is_set():
                if not self._open and not self._connect():
                    stop.wait(backoff.next_delay())
                    continue
                try:
                    data = self.transport.read(tc.read_timeout_s)
                except TransportError as exc:
                    self._lost(exc)
                    stop.wait(backoff.next_delay())
                    continue
                if data or (data is not None and self.transport.datagram):  # an empty datagram is malformed input
                    backoff.reset()
                    self._input.put(InputQueue.DATA, data, time.time())
        finally:
            self.transport.close()
            self._open = False
            self.state = driver_status_t.STATE_DISCONNECTED

    def _consume(self, items: list) -> None:
        for kind, data, t in items:
            if kind == InputQueue.DATA:
                self.handle_bytes(data, t)
            elif kind == InputQueue.CONNECTED:  # a new stream: forget partial lines and repeat references
                self.framing.reset()
                if getattr(self.transport, "joins_mid_stream", False):
                    self.framing.resync()  # a serial line opened while the relay sends starts mid-line
                self.processor.reset_stream()
            else:  # GAP: the queue dropped bytes; the partial line before it must not join the bytes after it
                self.framing.resync()
                self.processor.reset_stream()

    def run(self, stop_event: threading.Event | None = None, duration_s: float | None = None) -> None:
        """Run until ``stop_event`` is set (or ``duration_s`` seconds have passed).

        The calling thread parses, processes and publishes; a reader thread owns the transport.
        """
        stop = stop_event or self._stop
        reader_stop = threading.Event()
        reader = threading.Thread(target=self._read_loop, args=(reader_stop,), name="vz4000-reader", daemon=True)
        now = time.monotonic()
        self._next_status = now + 1.0 / self.config.lcm.status_rate_hz
        iv = self.config.stdout_interval_s
        self._next_print = now + iv if iv > 0 else float("inf")
        end = None if duration_s is None else now + duration_s
        reader.start()
        try:
            while not stop.is_set():
                now = time.monotonic()
                if end is not None and now >= end:
                    break
                wait = min(WAIT_SLICE_S, max(self._next_status - now, 0.0))
                self._consume(self._input.get(wait))
                self._periodic(time.monotonic())
        finally:
            reader_stop.set()
            reader.join(timeout=max(2.0, 4 * self.config.transport.read_timeout_s))

    def start(self) -> Vz4000Driver:
        """Run in a background thread; returns self."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("driver already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, args=(self._stop,), name="vz4000-driver", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the background thread and close the transport."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None

    @property
    def port(self) -> int | None:
        """Bound UDP port (UDP transport only, after the transport opened)."""
        return getattr(self.transport, "port", None)

    def __enter__(self) -> Vz4000Driver:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# -------------------------------------------------------------------------------------------------------------
# command line
# -------------------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``scripts/vz4000_driver``."""
    p = argparse.ArgumentParser(
        prog="vz4000_driver",
        description="VZ4000 motion-capture driver: reads marker frames from a VZ4000 relay (Astrobee UDP "
        "datagrams, KU ASCII over TCP, ASCII over serial) and publishes them on LCM "
        "(dmp_recognition_lcm.marker_frame_t, metres, calibrated world frame).",
    )
    p.add_argument("--config", default=None, help="YAML configuration (default: config/vz4000.yaml)")
    p.add_argument(
        "--source",
        default=None,
        help="override the transport: udp://HOST:PORT (listen), tcp://HOST:PORT (connect), "
        "/dev/ttyUSB0, serial:///dev/ttyS0?baudrate=115200, socket://HOST:PORT, loop://",
    )
    p.add_argument("--baudrate", type=int, default=None, help="serial baud rate (bit/s)")
    p.add_argument("--framing", choices=("astrobee", "ascii"), default=None, help="override the framing")
    p.add_argument(
        "--lcm-url", default=None, help="LCM URL (default: config lcm.url, else $LCM_DEFAULT_URL / LCM's default)"
    )
    p.add_argument("--frames-channel", default=None, help="LCM channel of the marker frames")
    p.add_argument("--status-channel", default=None, help="LCM channel of the driver status")
    p.add_argument("--status-interval", type=float, default=None, help="seconds between stdout status lines (0: none)")
    p.add_argument("--rate", type=float, default=None, help="expected device frame rate (Hz)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--quiet", action="store_true", help="no stdout output except errors")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the effective configuration (file, defaults and options) as YAML and exit",
    )
    return p


def config_from_args(args: argparse.Namespace) -> DriverConfig:
    """Configuration file plus command-line overrides."""
    overrides: dict = {}
    if args.source:
        overrides = parse_source_url(args.source)
    if args.baudrate is not None:
        overrides.setdefault("transport", {}).setdefault("serial", {})["baudrate"] = args.baudrate
    if args.framing:
        overrides.setdefault("framing", {})["kind"] = args.framing
    lcm = {}
    if args.lcm_url:
        lcm["url"] = args.lcm_url
    if args.frames_channel:
        lcm["frames_channel"] = args.frames_channel
    if args.status_channel:
        lcm["status_channel"] = args.status_channel
    if lcm:
        overrides["lcm"] = lcm
    if args.status_interval is not None:
        overrides["status"] = {"stdout_interval_s": args.status_interval}
    if args.rate is not None:
        overrides["expected_rate_hz"] = args.rate
    return load_config(args.config, overrides)


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/vz4000_driver``; returns the exit code (2: configuration, 3: LCM)."""
    args = build_parser().parse_args(argv)
    with schema.exit_on_config_error("vz4000_driver"):
        cfg = config_from_args(args)
        if args.print_config:
            print(yaml.safe_dump(schema.to_dict(cfg.file), sort_keys=False), end="")
            return 0
        try:
            driver = Vz4000Driver(cfg, print_fn=None if args.quiet else print_stdout)
        except LcmOpenError as exc:
            print(f"vz4000_driver: error: {exc}", file=sys.stderr)
            return EXIT_LCM
    stop = threading.Event()

    def _on_signal(signum, _frame):
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    if not args.quiet:
        print(
            f"[vz4000] driver: {driver.source} -> LCM {cfg.lcm.url or '(default URL)'} "
            f"{cfg.lcm.frames_channel} / {cfg.lcm.status_channel}",
            flush=True,
        )
    driver.run(stop, duration_s=args.duration)
    if not args.quiet:
        print(driver.status_line(), flush=True)
    return 0
