#!/usr/bin/env python3
"""Fault injection: the VZ4000 relay goes away for ``--down`` s of every ``--period`` s (default 1 of every 3)
for ``--duration`` s (default 120) over TCP (server closed), UDP (relay silent) and a pseudo-terminal (device
removed and re-created), on 127.0.0.1, with the driver and an LCM subscriber running in this process.

Printed per transport: the outages (completed: the relay came back), the driver's reconnects, the frames the
relay sent between the first and the last frame the subscriber received, the frames received, the frames lost,
the frames the driver counted as lost (``frames_dropped``: gaps in device time), and the loss the driver did not
count (goal 0). Exit code 1 when any loss is uncounted.

The simulator removes its pty's link during an outage, as udev removes a ``/dev/serial/by-id`` link when the
adapter goes. With ``--intruder`` (pty only) the link is a hand-made one, left pointing at the removed pty, and
another program takes the pseudo-terminal's device name each time the simulator removes it, as soon as the
driver has let go of it (``/dev/pts/N`` numbers are reused, lowest first, by every process on the machine), holds
it to the end and streams another
relay's frames on it, 1 s behind; the simulator's next pty gets another name and the link follows it. A driver
that stays on the old name reads the stranger from then on; one that counts drops from frame to frame counts the
stretch it stepped back over twice. The driver must follow the link and count each
device time once.

Usage: source tools/env.sh && python bench/fault_mocap.py [--duration 120] [--period 3] [--down 1] [--rate 100]
       [--transports tcp udp pty] [--intruder]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
import tty
from pathlib import Path

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.driver import Vz4000Driver
from dmp_recognition.mocap.framing import AsciiLineFraming
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame
from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
from dmp_recognition.testing.mocap import free_udp_port, unique_lcm_url
from dmp_recognition.testing.synthetic import synthetic_trials

TRANSPORTS = ("tcp", "udp", "pty")
FRAMES = "VZ4000_FRAMES"


class PtyIntruder:
    """Another program's pseudo-terminal taking a device name the simulator just freed (see ``--intruder``): it
    holds the name to the end of the run and streams another relay's ASCII frames on it (the same marker ids,
    device time ``lag_s`` behind the simulator's), as the other simulators on a shared machine do."""

    MAX_TRIES = 64

    def __init__(self, rate_hz: float, lag_s: float = 1.0) -> None:
        self.rate_hz, self.lag_s = float(rate_hz), float(lag_s)
        self.held: list = []  # [master, slave, bytes not yet written] per pty taken
        self.takeovers = 0
        self._t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._takers: list = []
        self._thread = threading.Thread(target=self._talk, name="pty-intruder", daemon=True)
        self._thread.start()

    def take_when_free(self, path: str, within_s: float) -> threading.Thread:
        """In a thread, wait until the device name ``path`` is free, then :meth:`take` it; give up after
        ``within_s`` seconds. The name stays allocated until every holder closed it: the simulator removed its
        end, but the driver still has the other open until it notices the hang-up."""

        def wait_and_take() -> None:
            deadline = time.monotonic() + within_s
            while not self._stop.is_set() and time.monotonic() < deadline:
                if not os.path.exists(path) and self.take(path):
                    return
                time.sleep(0.002)

        thread = threading.Thread(target=wait_and_take, name="pty-intruder-take", daemon=True)
        thread.start()
        self._takers.append(thread)
        return thread

    def take(self, path: str) -> bool:
        """Open ptys until one gets the device name ``path`` (lower free names first); keep that one."""
        spare = []
        try:
            for _ in range(self.MAX_TRIES):
                master, slave = os.openpty()
                if os.ttyname(slave) == path:
                    tty.setraw(slave)
                    os.set_blocking(master, False)
                    with self._lock:
                        self.held.append([master, slave, b""])
                    self.takeovers += 1
                    return True
                spare.append((master, slave))
            return False
        finally:
            for fds in spare:
                for fd in fds:
                    os.close(fd)

    def _talk(self) -> None:
        enc = AsciiLineFraming()
        xyz = [[100.0, 200.0, 300.0], [400.0, 500.0, 600.0], [700.0, 800.0, 900.0]]
        k = 0
        while not self._stop.wait(max(0.0, self._t0 + k / self.rate_hz - time.perf_counter())):
            line = enc.encode(k / self.rate_hz - self.lag_s, [1, 1, 1], [1, 2, 3], xyz)
            k += 1
            with self._lock:
                for h in self.held:  # whole lines only: the rest of a partly taken one first
                    try:
                        data = h[2] or line
                        h[2] = data[os.write(h[0], data) :]
                    except BlockingIOError:
                        pass

    def close(self) -> None:
        """Stop streaming and close every pty held."""
        self._stop.set()
        for thread in [self._thread, *self._takers]:
            thread.join(timeout=2.0)
        for master, slave, _ in self.held:
            os.close(master)
            os.close(slave)
        self.held = []


def run_case(transport: str, duration: float, period: float, down: float, rate: float, intruder: bool = False) -> dict:
    """One transport; returns the counts printed by :func:`main` (``intruder``: see ``--intruder``, pty only)."""
    url = unique_lcm_url()
    kind = {"tcp": "tcp", "udp": "udp", "pty": "serial"}[transport]
    over = {
        "lcm": {"url": url},
        "status": {"stdout_interval_s": 0},
        "expected_rate_hz": rate,
        "transport": {"kind": kind},
        "framing": {"kind": "astrobee" if kind == "udp" else "ascii"},
    }
    if kind == "udp":
        over["transport"]["udp"] = {"host": "127.0.0.1", "port": free_udp_port()}
    link = str(Path(tempfile.mkdtemp(prefix="vz4000_fault_")) / "vz4000")
    if kind == "serial":
        over["transport"]["serial"] = {"port": link}
    cfg = load_config(overrides=over)
    opts = SimOptions(
        rate_hz=rate,
        loop=True,
        noise_mm=0.05,
        transition_s=0.0,
        astrobee_time="device",
        disconnect_every_s=period - down,
        disconnect_for_s=down,
        record_send_times=True,
        keep_link_while_down=intruder,
    )
    ts = synthetic_trials(1, rate_hz=30.0)
    mode = {"tcp": "tcp", "udp": "udp", "pty": "pty"}[transport]
    thief = PtyIntruder(rate) if intruder and mode == "pty" else None

    def on_event(ev) -> None:  # in the simulator thread, right after it removed its pty
        if thief is not None and ev.kind == "down" and sim.pty_path:
            thief.take_when_free(sim.pty_path, within_s=0.8 * down)

    sim = Vz4000Simulator(
        ts,
        cfg,
        mode=mode,
        host="127.0.0.1",
        port=cfg.transport.udp_port if mode == "udp" else 0,
        link=link,
        options=opts,
        on_event=on_event,
    )
    col = LcmCollector(url, {FRAMES: decode_marker_frame}, maxlen=10_000_000).start()
    sim.start()  # binds the TCP port / creates the pty first
    if mode == "tcp":
        cfg.transport.tcp_port = sim.port
    drv = Vz4000Driver(cfg, print_fn=None).start()
    try:
        time.sleep(duration)
        # the relay stays up at the end, so the last outage shows as a gap before the last frame received
        while sim.down:
            time.sleep(0.05)
        time.sleep(min(1.0, period - down) * 0.5)
    finally:
        sim.stop()
        time.sleep(0.5)
        drv.stop()
        col.stop()
        if thief is not None:
            thief.close()
    frames = col.get(FRAMES)
    if not frames:
        raise SystemExit(f"{transport}: no frame received")
    # the driver counts drops from the first frame it published; an intruder's frames from before that device
    # time (the simulator's, sent before the driver connected) are no frames the driver could have lost
    first = round(frames[0].device_time * rate)
    got = sorted({i for i in (round(f.device_time * rate) for f in frames) if i >= first})
    last = got[-1]
    emitted = last - first + 1  # the relay emits one frame per device period (sent, or lost while it is down)
    lost = emitted - len(got)
    c = drv.counters()
    # completed outages (the relay came back): on a slow host another one may begin just before the simulator is
    # stopped, and it leaves no gap between received frames to count
    outages = sum(1 for e in sim.events if e.kind == "up")
    return {
        "transport": transport,
        "outages": outages,
        "reconnects": c["reconnects"],
        "emitted": emitted,
        "received": len(got),
        "lost": lost,
        "counted": c["frames_dropped"],
        "uncounted": lost - c["frames_dropped"],
        "parse_errors": c["parse_errors"],
        "internal_errors": c["internal_errors"],
        "takeovers": thief.takeovers if thief is not None else 0,
    }


def main(argv: list | None = None) -> int:
    """Entry point; returns 1 when the driver left a loss uncounted."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=120.0, help="seconds per transport (default 120)")
    p.add_argument("--period", type=float, default=3.0, help="seconds of one up + down cycle (default 3)")
    p.add_argument("--down", type=float, default=1.0, help="seconds the relay is gone per cycle (default 1)")
    p.add_argument("--rate", type=float, default=100.0, help="frame rate, Hz (default 100)")
    p.add_argument("--transports", nargs="+", choices=TRANSPORTS, default=list(TRANSPORTS))
    p.add_argument(
        "--intruder", action="store_true", help="pty: another program takes the freed device name at every outage"
    )
    args = p.parse_args(argv)
    if not 0 < args.down < args.period:
        p.error("need 0 < --down < --period")
    print(
        f"| transport | outages | reconnects | frames sent | received | lost | counted by the driver | uncounted |"
        f"   ({args.down:g} s of every {args.period:g} s, {args.duration:g} s, {args.rate:g} Hz)"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    bad = False
    for tr in args.transports:
        r = run_case(tr, args.duration, args.period, args.down, args.rate, intruder=args.intruder)
        bad |= r["uncounted"] != 0
        print(
            f"| {r['transport']} | {r['outages']} | {r['reconnects']} | {r['emitted']} | {r['received']} | "
            f"{r['lost']} | {r['counted']} | {r['uncounted']} |",
            flush=True,
        )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
