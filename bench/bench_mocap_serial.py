#!/usr/bin/env python3
"""VZ4000 driver at 1 kHz over a pseudo-terminal (the serial path) and UDP, idle and under CPU load: frames lost
between the simulator and the LCM subscriber, where they were lost, and whether the driver counted them.

The driver runs as its own process (scripts/vz4000_driver); the simulator and the LCM subscriber run in this
process; ``--load N`` starts N busy-looping processes for the measured time (the machine's cores are shared).
For every transport the bench prints: frames the simulator emitted, frames the line refused before the driver
(pty buffer full: the simulator counts them), frames the subscriber received, and the driver's own counts
(device-time gaps ``frames_dropped``, ``parse_errors``, ``bytes_overflowed``). "uncounted" is the loss the
driver's counters do not explain (goal: 0).

Usage: source tools/env.sh && python bench/bench_mocap_serial.py [--duration 15] [--load 2] [--rate 1000]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame
from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
from dmp_recognition.testing.mocap import free_udp_port, unique_lcm_url
from dmp_recognition.testing.synthetic import synthetic_trials
from dmp_recognition_lcm import driver_status_t

ROOT = Path(__file__).resolve().parents[1]
RECV_BUF_BYTES = 8 * 1024 * 1024


def _spin(stop) -> None:
    while not stop.is_set():
        for _ in range(100_000):
            pass


def _counts(status) -> dict:
    return {
        k: int(getattr(status, k, 0))
        for k in (
            "frames_dropped",
            "parse_errors",
            "bytes_overflowed",
            "frames_published",
            "time_rejections",
            "internal_errors",
        )
    }


def run_case(transport: str, rate: float, duration: float, load: int, reader: str = "process") -> dict:
    """One measurement; returns the counts (see the module docstring)."""
    url = unique_lcm_url() + f"&recv_buf_size={RECV_BUF_BYTES}"
    cfg = load_config()
    cfg_path = os.path.join(tempfile.mkdtemp(prefix="vz4000_bench_"), "vz4000.yaml")
    with open(cfg_path, "w", encoding="utf-8") as f:  # the shipped config with the serial reader chosen here
        f.write((ROOT / "config" / "vz4000.yaml").read_text().replace("reader: process", f"reader: {reader}"))
    opts = SimOptions(
        rate_hz=rate, loop=True, astrobee_time="device", transition_s=0.0, record_send_times=True, noise_mm=0.05
    )
    ts = synthetic_trials(1, rate_hz=30.0)
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}:{os.environ.get('PYTHONPATH', '')}"}
    if transport == "udp":
        port = free_udp_port()
        source, framing = f"udp://127.0.0.1:{port}", "astrobee"
        sim = Vz4000Simulator(ts, cfg, mode="udp", port=port, options=opts)
    else:
        link = os.path.join(tempfile.mkdtemp(prefix="vz4000_bench_"), "vz4000")
        source, framing = link, "ascii"
        sim = Vz4000Simulator(ts, cfg, mode="pty", link=link, options=opts)
    col = LcmCollector(
        url, {"VZ4000_FRAMES": decode_marker_frame, "VZ4000_STATUS": driver_status_t.decode}, maxlen=10_000_000
    ).start()
    stop = mp.Event()
    spinners = [mp.Process(target=_spin, args=(stop,), daemon=True) for _ in range(load)]
    cmd = [
        sys.executable,
        str(ROOT / "scripts" / "vz4000_driver"),
        "--config",
        cfg_path,
        "--source",
        source,
        "--framing",
        framing,
        "--lcm-url",
        url,
        "--rate",
        str(rate),
        "--quiet",
    ]
    drv = None
    try:
        sim.start()
        drv = subprocess.Popen(cmd, env=env)
        connected = lambda m: m.connection_state == driver_status_t.STATE_CONNECTED  # noqa: E731
        if not col.wait_for("VZ4000_STATUS", 1, timeout_s=15, predicate=connected):
            raise SystemExit("driver did not connect")
        time.sleep(1.0)  # warm-up, not measured
        n = len(col.get("VZ4000_STATUS"))
        col.wait_for("VZ4000_STATUS", n + 1, timeout_s=3)
        before = _counts(col.get("VZ4000_STATUS")[-1])
        refused0 = sim.frames_refused
        t_a = time.time()
        for s in spinners:
            s.start()
        time.sleep(duration)
        stop.set()
        for s in spinners:
            s.join(timeout=5)
        t_b = time.time()
        refused = sim.frames_refused - refused0
        # the stream goes on unloaded: the driver drains its backlog and sees the frames after the window, so a
        # loss at the window's end shows as a gap too; its status then covers the whole window (and a bit more)
        time.sleep(2.0)
        sim.stop()
        n = len(col.get("VZ4000_STATUS"))
        col.wait_for("VZ4000_STATUS", n + 1, timeout_s=3)
        after = _counts(col.get("VZ4000_STATUS")[-1])
    finally:
        stop.set()
        sim.stop()
        if drv is not None:
            drv.terminate()
            drv.wait(timeout=5)
        col.stop()
    received = {round(f.device_time, 6) for f in col.get("VZ4000_FRAMES")}
    window = [round(d, 6) for d, t, _ in sim.send_log if t_a <= t <= t_b]  # refused frames included
    lost = sum(1 for d in window if d not in received)  # refused frames are in the window and never received
    d = {k: after[k] - before[k] for k in after}
    name = f"{transport} ({framing}, {reader} reader)" if transport == "pty" else f"{transport} ({framing})"
    return {
        "transport": name,
        "load": load,
        "emitted": len(window),
        "refused": refused,
        "received": len(window) - lost,
        "lost": lost,
        **d,
        "uncounted": max(lost - d["frames_dropped"], 0),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=15.0, help="seconds streamed per case")
    p.add_argument("--rate", type=float, default=1000.0, help="frame rate, Hz")
    p.add_argument("--load", type=int, default=2, help="busy-looping processes during the loaded cases")
    p.add_argument("--transports", nargs="+", default=["pty", "udp"], choices=("pty", "udp"))
    p.add_argument(
        "--readers",
        nargs="+",
        default=["process"],
        choices=("process", "inline"),
        help="serial reader(s) compared on the pty (transport.serial.reader)",
    )
    p.add_argument("--loads", nargs="+", type=int, default=None, help="CPU loads to run (default: 0 and --load)")
    p.add_argument("--repeat", type=int, default=1, help="run every case this many times (interleaved)")
    args = p.parse_args()
    rows = []
    for _ in range(args.repeat):
        for load in args.loads if args.loads is not None else (0, args.load):
            for tr in args.transports:
                for reader in args.readers if tr == "pty" else ["-"]:
                    rows.append(run_case(tr, args.rate, args.duration, load, reader if tr == "pty" else "process"))
    print(
        f"| transport | CPU load | frames emitted | refused by the line | received | lost | lost % | "
        f"driver: dropped (gaps) | parse errors | bytes overflowed | uncounted |   ({args.rate:g} Hz, "
        f"{args.duration:g} s)"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        pct = 100.0 * r["lost"] / max(r["emitted"], 1)
        print(
            f"| {r['transport']} | {r['load']} | {r['emitted']} | {r['refused']} | {r['received']} | "
            f"{r['lost']} | {pct:.2f} % | {r['frames_dropped']} | {r['parse_errors']} | {r['bytes_overflowed']} | "
            f"{r['uncounted']} |"
        )


if __name__ == "__main__":
    main()
