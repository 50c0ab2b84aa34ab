#!/usr/bin/env python3
"""Mutation fuzzer of the VZ4000 input path: each framing parser, the processing stage, and the whole driver
over each transport (UDP datagrams, a TCP relay, a pseudo-terminal serial line), on 127.0.0.1 only.

Inputs are valid relay frames (seeded, 0 to 40 markers) mutated at the byte, value and token level: bit
flips, inserted / deleted / repeated bytes, truncation, float64 slots and ASCII tokens replaced by extreme
values (NaN, +-inf, +-1e308, denormals, -0, ids beyond 65535, device times far in the past or the future),
control characters and lines far longer than the line limit.

Per target it prints the inputs fed, the crashes (an exception out of the parser or processing; for the
driver: its thread ending, an internal error, or a status message that does not encode), the invariant
violations (a published frame with a non-finite or out-of-range coordinate or device time), the hangs (one
input taking longer than ``--hang-s``, or a driver making no progress for that long), the slowest input, and
the RSS growth of this process after a warm-up. Exit code 1 when any crash, violation or hang occurred.

Usage: source tools/env.sh && python bench/fuzz_mocap.py [--target all] [--inputs 1000000] [--seconds 60] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.driver import Vz4000Driver
from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming, RawFrame
from dmp_recognition.mocap.processing import MAX_ABS_DEVICE_TIME_S, FrameProcessor
from dmp_recognition.testing.mocap import RelayPeer, unique_lcm_url

PARSER_TARGETS = ("astrobee", "ascii", "ascii-datagram", "processing")
DRIVER_TARGETS = ("driver-udp", "driver-tcp", "driver-serial")
TARGETS = PARSER_TARGETS + DRIVER_TARGETS
SPECIAL_FLOATS = (
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    5e-324,
    -0.0,
    0.0,
    2.0**53,
    2.0**63,
    65535.0,
    65535.5,
    65536.0,
    -1.0,
    1e11,
    -1e11,
    1e4,
    1e5,
    100000.5,
    1.7e9,
    1e18,
)
SPECIAL_TOKENS = (
    b"nan",
    b"NaN",
    b"inf",
    b"-inf",
    b"Infinity",
    b"1e308",
    b"-1e308",
    b"1e400",
    b"-1e400",
    b"1e-400",
    b"-0",
    b"+5",
    b"0x10",
    b"1_000",
    b"",
    b"\x00",
    b"Channel0",
    b"Channel65535",
    b"Channel65536",
    b"Channel99999",
    b"65535:65535",
    b"65536:1",
    b"1:",
    b":1",
    b"1:2:3",
    b"9" * 400,
    b"1e18",
    b"1e11",
    b"-1e11",
    b"\xd9\xa3",
    b"1.7e9",
    b"100000.5",
)
CONTROL = (b"\r", b"\t", b"\x0b", b"\x0c", b"\x00", b"\n", b"\r\n", b"\x1c", b"\x85", b"\xa0")
WORLD_MM = np.array([[250.0, -350.0, 1500.0], [-170.0, -150.0, 1150.0], [170.0, -150.0, 1150.0]])


# ------------------------------------------------------------------------------------------------------------
# inputs
# ------------------------------------------------------------------------------------------------------------
class Mutator:
    """Seeded generator of mutated relay frames (bytes)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.astrobee = AstrobeeFraming()
        self.ascii = AsciiLineFraming()
        self.k = 0

    def _valid(self, kind: str) -> bytes:
        rng = self.rng
        n = int(rng.choice([0, 1, 3, 3, 3, 10, 33, 40]))
        if kind == "ascii" and n == 0:
            n = 1
        ids = np.arange(1, n + 1)
        xyz = np.resize(WORLD_MM, (max(n, 1), 3))[:n] + rng.normal(0, 0.5, (n, 3))
        self.k += 1
        t = 1000.0 + self.k / 30.0
        if kind == "astrobee":
            return self.astrobee.encode(t, np.ones(n), ids, xyz)
        style = "channel" if rng.random() < 0.7 else "pair"
        return self.ascii.encode(t, np.ones(n, dtype=int), ids, xyz, id_style=style)

    def _mutate_bytes(self, b: bytearray) -> None:
        rng = self.rng
        op = int(rng.integers(0, 8))
        if not b:
            b += bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
            return
        i = int(rng.integers(0, len(b)))
        if op == 0:
            b[i] ^= 1 << int(rng.integers(0, 8))
        elif op == 1:
            b[i] = int(rng.integers(0, 256))
        elif op == 2:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 16)), dtype=np.uint8))
        elif op == 3:
            del b[i : i + int(rng.integers(1, 16))]
        elif op == 4:
            del b[i:]
        elif op == 5:
            j = int(rng.integers(i, len(b) + 1))
            b[j:j] = b[i:j] * int(rng.integers(1, 4))
        elif op == 6:
            b[i:i] = CONTROL[int(rng.integers(0, len(CONTROL)))]
        else:
            b += bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))

    def _mutate_slots(self, b: bytearray, order: str = "<") -> None:
        n_slots = len(b) // 8
        if n_slots == 0:
            return
        for _ in range(int(self.rng.integers(1, 4))):
            slot = 0 if self.rng.random() < 0.3 else int(self.rng.integers(0, n_slots))
            v = SPECIAL_FLOATS[int(self.rng.integers(0, len(SPECIAL_FLOATS)))]
            if self.rng.random() < 0.3:
                v = float(self.rng.choice([-1, 1])) * 10.0 ** float(self.rng.uniform(-320, 308))
            b[8 * slot : 8 * slot + 8] = struct.pack(order + "d", v)

    def _mutate_tokens(self, line: bytes) -> bytes:
        toks = line.rstrip(b"\n").split(b" ")
        for _ in range(int(self.rng.integers(1, 4))):
            i = int(self.rng.integers(0, len(toks)))
            r = self.rng.random()
            if r < 0.6:
                toks[i] = SPECIAL_TOKENS[int(self.rng.integers(0, len(SPECIAL_TOKENS)))]
            elif r < 0.8:
                del toks[i]
                if not toks:
                    toks = [b""]
            else:
                toks.insert(i, SPECIAL_TOKENS[int(self.rng.integers(0, len(SPECIAL_TOKENS)))])
        return b" ".join(toks) + b"\n"

    def astrobee_datagram(self) -> bytes:
        """One mutated Astrobee datagram."""
        r = self.rng.random()
        if r < 0.05:
            n = int(self.rng.integers(0, 8))
            return bytes(self.rng.integers(0, 256, 8 + 40 * n, dtype=np.uint8))
        b = bytearray(self._valid("astrobee"))
        if r < 0.55:
            self._mutate_slots(b)
        if r >= 0.45 or self.rng.random() < 0.2:
            for _ in range(int(self.rng.integers(1, 4))):
                self._mutate_bytes(b)
        return bytes(b)

    def ascii_line(self) -> bytes:
        """One mutated ASCII line (usually newline-terminated)."""
        r = self.rng.random()
        if r < 0.02:
            return b"1.0 Channel1 " + b"1" * int(self.rng.integers(60_000, 120_000)) + b" 2 3\n"
        line = self._valid("ascii")
        if r < 0.55:
            line = self._mutate_tokens(line)
        b = bytearray(line)
        if r >= 0.45 or self.rng.random() < 0.2:
            for _ in range(int(self.rng.integers(1, 4))):
                self._mutate_bytes(b)
        return bytes(b)

    def raw_frame(self) -> RawFrame:
        """A structurally valid frame with extreme values (device time, coordinates) for the processing stage."""
        rng = self.rng
        n = int(rng.choice([0, 1, 3, 10]))
        self.k += 1
        t = 1000.0 + self.k / 30.0
        if rng.random() < 0.3:
            t = SPECIAL_FLOATS[int(rng.integers(0, len(SPECIAL_FLOATS)))]
        xyz = np.resize(WORLD_MM, (max(n, 1), 3))[:n] + rng.normal(0, 0.5, (n, 3))
        if n and rng.random() < 0.3:
            xyz[int(rng.integers(0, n)), int(rng.integers(0, 3))] = float(rng.choice([0.0, 1e5, -1e5, 5e-324, 1e-3]))
        ids = np.arange(1, n + 1, dtype=np.int32)
        if n > 1 and rng.random() < 0.1:
            ids = rng.permutation(ids).astype(np.int32)
        return RawFrame(
            device_time=float(t),
            tcm_id=np.ones(n, dtype=np.int32),
            led_id=ids,
            xyz_mm=xyz,
            visible=~(xyz == 0).any(axis=1),
        )


# ------------------------------------------------------------------------------------------------------------
# checks
# ------------------------------------------------------------------------------------------------------------
@dataclass
class Report:
    """Outcome of one target."""

    target: str
    inputs: int = 0
    crashes: int = 0
    violations: int = 0
    hangs: int = 0
    slowest_ms: float = 0.0
    seconds: float = 0.0
    rss_growth_kb: int = 0
    frames: int = 0
    first_failure: str = ""
    notes: dict = field(default_factory=dict)

    @property
    def failed(self) -> bool:
        """True when anything went wrong."""
        return bool(self.crashes or self.violations or self.hangs)

    def fail(self, kind: str, what: str) -> None:
        """Count one failure of ``kind`` (crashes / violations / hangs) described by ``what``."""
        setattr(self, kind, getattr(self, kind) + 1)
        if not self.first_failure:
            self.first_failure = f"{kind}: {what}"


def rss_kb() -> int:
    """Resident set size of this process, kB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


def check_raw(frame: RawFrame, max_abs_mm: float) -> str:
    """Invariant of a parsed frame; "" when it holds."""
    xyz = frame.xyz_mm
    if xyz.size and (not np.isfinite(xyz).all() or np.abs(xyz).max() > max_abs_mm):
        return f"coordinate out of range in a parsed frame: {xyz.tolist()[:2]}"
    if frame.n_markers and (frame.tcm_id.min() < 0 or frame.led_id.min() < 0 or frame.led_id.max() > 65535):
        return "marker id out of range in a parsed frame"
    if len(set(frame.keys())) != frame.n_markers:
        return "duplicate marker in a parsed frame"
    return ""


def check_published(frame) -> str:
    """Invariant of a published frame; "" when it holds."""
    t = frame.device_time
    if not (math.isnan(t) or abs(t) <= MAX_ABS_DEVICE_TIME_S):
        return f"published device time {t!r}"
    pos = frame.position[frame.visible]
    if pos.size and (not np.isfinite(pos).all() or np.abs(pos).max() > 1e3):
        return "published position not finite or beyond 1 km"
    if np.isfinite(frame.position[~frame.visible]).any():
        return "position given for a marker that is not visible"
    return ""


# ------------------------------------------------------------------------------------------------------------
# parser targets
# ------------------------------------------------------------------------------------------------------------
def fuzz_parser(target: str, n_inputs: int, seconds: float, seed: int, hang_s: float) -> Report:
    """Feed mutated inputs straight into a parser (or the processing stage) in this thread."""
    rep = Report(target)
    mut = Mutator(seed)
    cfg = load_config(overrides={"framing": {"kind": "ascii" if target.startswith("ascii") else "astrobee"}})
    parser = cfg.framing.make()
    proc = FrameProcessor(cfg)
    gen = {
        "astrobee": mut.astrobee_datagram,
        "ascii": mut.ascii_line,
        "ascii-datagram": mut.ascii_line,
        "processing": mut.raw_frame,
    }[target]
    t_start = time.monotonic()
    warm_rss = None
    host = 1000.0
    for i in range(n_inputs):
        if i == min(1000, n_inputs // 10):
            warm_rss = rss_kb()
        if time.monotonic() - t_start > seconds:
            break
        data = gen()
        host += 1 / 30.0
        t0 = time.perf_counter()
        try:
            if target == "processing":
                raws = [data]
            elif target == "ascii":
                raws = parser.feed(data)
            else:
                raws = parser.feed_datagram(data)
            for raw in raws:
                bad = check_raw(raw, parser.max_abs_mm)
                if bad:
                    rep.fail("violations", bad)
                out = proc.process(raw, host)
                if out is not None:
                    rep.frames += 1
                    bad = check_published(out)
                    if bad:
                        rep.fail("violations", bad)
        except Exception as exc:  # noqa: BLE001 - that is what a fuzzer looks for
            rep.fail(
                "crashes",
                f"{type(exc).__name__}: {exc} on input {bytes(data)[:80]!r}"
                if isinstance(data, bytes)
                else f"{type(exc).__name__}: {exc}",
            )
        dt = time.perf_counter() - t0
        rep.slowest_ms = max(rep.slowest_ms, 1e3 * dt)
        if dt > hang_s:
            rep.fail("hangs", f"one input took {dt:.2f} s")
        rep.inputs += 1
    rep.seconds = time.monotonic() - t_start
    rep.rss_growth_kb = rss_kb() - (warm_rss if warm_rss is not None else rss_kb())
    rep.notes = {"parse_errors": parser.stats.errors, "time_rejections": getattr(proc.stats, "time_rejections", 0)}
    return rep


# ------------------------------------------------------------------------------------------------------------
# driver targets
# ------------------------------------------------------------------------------------------------------------


def _finish(rep: Report, drv, alive: bool, t_start: float, warm_rss: int | None) -> None:
    """Fill the report's crash count, time, RSS growth and counters once the driver stopped."""
    if not alive and not rep.crashes:
        rep.fail("crashes", f"driver thread ended; last error: {drv.last_error}")
    c = drv.counters()
    if c["internal_errors"]:
        rep.crashes += c["internal_errors"]
        rep.first_failure = rep.first_failure or f"crashes: {drv.last_error}"
    rep.seconds = time.monotonic() - t_start
    rep.rss_growth_kb = rss_kb() - (warm_rss if warm_rss is not None else rss_kb())
    rep.notes = {
        k: c[k] for k in ("parse_errors", "time_rejections", "frames_published", "reconnects", "bytes_overflowed")
    }


def _wait_below(sent: int, key: str, window: int, drv, done: dict, hang_s: float) -> str:
    """Wait until ``sent - done[key]`` <= ``window``: ``"ok"``, ``"dead"`` (driver thread ended), ``"lost"`` (UDP:
    no progress, a datagram was lost) or ``"hang"`` (stream: no progress for ``hang_s`` seconds)."""
    last_progress, last_done = time.monotonic(), (done["bytes"], done["items"])
    while sent - done[key] > window:
        if not drv._thread.is_alive():
            return "dead"
        now = time.monotonic()
        if (done["bytes"], done["items"]) != last_done:
            last_done, last_progress = (done["bytes"], done["items"]), now
        elif now - last_progress > hang_s:
            return "lost" if drv.transport.datagram else "hang"
        time.sleep(0.0005)
    return "ok"


def fuzz_driver(target: str, n_inputs: int, seconds: float, seed: int, hang_s: float) -> Report:
    """Send mutated frames to a running :class:`Vz4000Driver` over a real transport on 127.0.0.1."""
    kind = target.split("-", 1)[1]
    rep = Report(target)
    mut = Mutator(seed)
    framing = "astrobee" if kind == "udp" else "ascii"
    # a private multicast URL nobody subscribes to (memq:// would queue every message until handled)
    url = unique_lcm_url()
    cfg = load_config(
        overrides={
            "transport": {"kind": kind},
            "framing": {"kind": framing},
            "lcm": {"url": url, "status_rate_hz": 20.0},
            "status": {"stdout_interval_s": 0},
            "expected_rate_hz": 30.0,
        }
    )
    relay = RelayPeer(kind, cfg)
    drv = Vz4000Driver(cfg, print_fn=None)
    done = {"bytes": 0, "items": 0}
    handle = drv.handle_bytes

    def counted(data, host_time_s=None):
        n = handle(data, host_time_s)
        done["bytes"] += len(data)
        done["items"] += 1
        return n

    drv.handle_bytes = counted

    def on_frame(frame):
        rep.frames += 1
        bad = check_published(frame)
        if bad:
            rep.fail("violations", bad)

    drv.on_frame = on_frame
    gen = mut.astrobee_datagram if kind == "udp" else mut.ascii_line
    window = 64 if kind == "udp" else (8_000 if kind == "serial" else 256_000)
    sent_bytes = sent_items = 0
    t_start = time.monotonic()
    warm_rss = None
    drv.start()
    try:
        end = time.monotonic() + 15
        while drv.state != 2 and time.monotonic() < end:
            time.sleep(0.01)
        relay.connect()
        for i in range(n_inputs):
            if i == min(1000, n_inputs // 10):
                warm_rss = rss_kb()
            if time.monotonic() - t_start > seconds:
                break
            data = gen()
            if kind == "serial":
                data = data[:4000]  # the pty holds 16 kB: keep every write well inside it
            # flow control: never more than `window` datagrams / bytes in flight (no loss, no unbounded backlog)
            sent, key = (sent_items, "items") if kind == "udp" else (sent_bytes, "bytes")
            waited = _wait_below(sent, key, window, drv, done, hang_s)
            if waited == "lost":  # a datagram lost by the socket (not the driver's fault): move on
                sent_items = done["items"]
            elif waited == "hang":
                rep.fail("hangs", f"driver made no progress for {hang_s:g} s")
                break
            if not drv._thread.is_alive():
                rep.fail("crashes", f"driver thread ended; last error: {drv.last_error}")
                break
            relay.send(data)
            sent_bytes += len(data)
            sent_items += 1
            rep.inputs += 1
            if i % 500 == 0:
                try:
                    drv.status_message().encode()
                except Exception as exc:  # noqa: BLE001
                    rep.fail("crashes", f"status does not encode: {type(exc).__name__}: {exc}")
    finally:
        time.sleep(0.3)
        alive = drv._thread is not None and drv._thread.is_alive()
        drv.stop()
        relay.close()
    _finish(rep, drv, alive, t_start, warm_rss)
    return rep


def run(target: str, n_inputs: int, seconds: float, seed: int, hang_s: float) -> Report:
    """Fuzz one target; see the module docstring."""
    if target in DRIVER_TARGETS:
        return fuzz_driver(target, n_inputs, seconds, seed, hang_s)
    return fuzz_parser(target, n_inputs, seconds, seed, hang_s)


def main(argv: list | None = None) -> int:
    """Entry point; returns the exit code (1 on any crash, violation or hang)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--target", choices=TARGETS + ("all",), default="all", help="what to fuzz (default: all)")
    p.add_argument("--inputs", type=int, default=1_000_000, help="inputs per target (default 1,000,000)")
    p.add_argument("--seconds", type=float, default=600.0, help="time bound per target, s (default 600)")
    p.add_argument("--seed", type=int, default=0, help="seed of the input generator")
    p.add_argument("--hang-s", type=float, default=5.0, help="an input (or no progress) this long is a hang, s")
    args = p.parse_args(argv)
    targets = TARGETS if args.target == "all" else (args.target,)
    failed = False
    print(
        "| target | inputs | seconds | crashes | violations | hangs | slowest input | RSS growth | frames published |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for t in targets:
        r = run(t, args.inputs, args.seconds, args.seed, args.hang_s)
        failed |= r.failed
        print(
            f"| {r.target} | {r.inputs} | {r.seconds:.1f} | {r.crashes} | {r.violations} | {r.hangs} | "
            f"{r.slowest_ms:.1f} ms | {r.rss_growth_kb} kB | {r.frames} |",
            flush=True,
        )
        if r.first_failure:
            print(f"  first failure: {r.first_failure}", flush=True)
        print(f"  counters: {r.notes}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
