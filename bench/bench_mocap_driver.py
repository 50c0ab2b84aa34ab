#!/usr/bin/env python3
"""VZ4000 driver end to end: latency from simulator send to LCM receive (median, p99) at 30 Hz and 1 kHz,
frames lost at 1 kHz over 60 s (goal 0), and the driver process's CPU use.

The driver runs as its own process (scripts/vz4000_driver) on a private LCM URL; the simulator and the LCM
subscriber run in this process. Latency = subscriber receive time - simulator send time (same host clock) of
the frame with the same device time; it includes framing, processing, LCM encoding, multicast loopback and the
subscriber's decoding.

Usage: source tools/env.sh && python bench/bench_mocap_driver.py [--loss-duration 60] [--latency-duration 20]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame
from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
from dmp_recognition.testing.mocap import free_tcp_port, free_udp_port, unique_lcm_url
from dmp_recognition.testing.synthetic import synthetic_trials
from dmp_recognition_lcm import driver_status_t

ROOT = Path(__file__).resolve().parents[1]
CLK_TCK = os.sysconf("SC_CLK_TCK")
RECV_BUF_BYTES = 2 * 1024 * 1024


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def run_case(transport: str, rate: float, duration: float) -> dict:
    # a larger receive buffer for the subscriber: at 1 kHz a 60 ms stall of this (busy) process would otherwise
    # overflow the default 208 kB socket buffer and lose messages between LCM and the subscriber
    url = unique_lcm_url() + f"&recv_buf_size={RECV_BUF_BYTES}"
    cfg = load_config()
    # transition_s=0: no hidden-wrist frames between trials, which over Astrobee UDP (no tracker time) would be
    # exact repeats of each other and rightly not republished
    opts = SimOptions(
        rate_hz=rate,
        loop=True,
        astrobee_time="device",
        record_send_times=True,
        transition_s=0.0,
        wait_for_client=transport == "tcp",
    )
    ts = synthetic_trials(1, rate_hz=30.0)
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}:{os.environ.get('PYTHONPATH', '')}"}
    if transport == "udp":
        port = free_udp_port()
        source, framing = f"udp://127.0.0.1:{port}", "astrobee"
        sim = Vz4000Simulator(ts, cfg, mode="udp", port=port, options=opts)
    else:
        port = free_tcp_port()
        source, framing = f"tcp://127.0.0.1:{port}", "ascii"
        sim = Vz4000Simulator(ts, cfg, mode="tcp", port=port, options=opts)
    col = LcmCollector(
        url, {"VZ4000_FRAMES": decode_marker_frame, "VZ4000_STATUS": driver_status_t.decode}, maxlen=10_000_000
    ).start()
    cmd = [
        sys.executable,
        str(ROOT / "scripts" / "vz4000_driver"),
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
    drv = subprocess.Popen(cmd, env=env)
    try:
        if not col.wait_for("VZ4000_STATUS", 1, timeout_s=10):
            raise SystemExit("driver did not start")
        sim.start()
        time.sleep(min(2.0, 0.1 * duration))  # warm-up, not measured
        n0 = len(sim.send_log)
        c0, t0 = cpu_seconds(drv.pid), time.monotonic()
        time.sleep(duration)
        c1, t1 = cpu_seconds(drv.pid), time.monotonic()
        n1 = len(sim.send_log)
        sim.stop()
        time.sleep(0.5)
        status = col.get("VZ4000_STATUS")[-1]
    finally:
        sim.stop()
        drv.terminate()
        drv.wait(timeout=5)
        col.stop()
    measured = sim.send_log[n0:n1]
    recv = {}
    for f, t in zip(col.get("VZ4000_FRAMES"), col.receive_times["VZ4000_FRAMES"]):
        recv.setdefault(round(f.device_time, 6), t)
    lat = np.array([recv[round(d, 6)] - ts_ for d, ts_, _ in measured if round(d, 6) in recv])
    seq = np.array([f.sequence for f in col.get("VZ4000_FRAMES")])
    lcm_gaps = int((np.diff(seq) - 1).clip(min=0).sum()) if seq.size > 1 else 0
    return {
        "transport": f"{transport} ({framing})",
        "rate": rate,
        "duration": t1 - t0,
        "sent": len(measured),
        "received": lat.size,
        "lost": len(measured) - lat.size,
        "median_ms": 1e3 * float(np.median(lat)),
        "p99_ms": 1e3 * float(np.percentile(lat, 99)),
        "max_ms": 1e3 * float(lat.max()),
        "cpu_pct": 100.0 * (c1 - c0) / (t1 - t0),
        "parse_errors": status.parse_errors,
        "repeats": status.frames_repeated,
        "half": status.frames_half_updated,
        "reconnects": status.reconnects,
        "lcm_gaps": lcm_gaps,
        "published": status.frames_published,
        "dropped": status.frames_dropped,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--latency-duration", type=float, default=20.0, help="seconds measured at 30 Hz")
    p.add_argument("--loss-duration", type=float, default=60.0, help="seconds measured at 1 kHz")
    p.add_argument("--transports", nargs="+", default=["udp", "tcp"], choices=("udp", "tcp"))
    args = p.parse_args()
    rows = []
    for tr in args.transports:
        rows.append(run_case(tr, 30.0, args.latency_duration))
        rows.append(run_case(tr, 1000.0, args.loss_duration))
    print("| transport | rate | measured | frames sent | lost | latency median | p99 | max | driver CPU |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['transport']} | {r['rate']:g} Hz | {r['duration']:.0f} s | {r['sent']} | {r['lost']} | "
            f"{r['median_ms']:.2f} ms | {r['p99_ms']:.2f} ms | {r['max_ms']:.2f} ms | {r['cpu_pct']:.1f} % |"
        )
    for r in rows:
        print(
            f"{r['transport']} {r['rate']:g} Hz: driver published {r['published']}, parse errors "
            f"{r['parse_errors']}, repeats {r['repeats']}, half-updated {r['half']}, dropped (device-time gaps) "
            f"{r['dropped']}, reconnects {r['reconnects']}; sequence gaps seen by the subscriber {r['lcm_gaps']}"
        )


if __name__ == "__main__":
    main()
