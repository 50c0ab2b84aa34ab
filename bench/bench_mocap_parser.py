#!/usr/bin/env python3
"""Throughput of the VZ4000 framing layer (markers/s; goal >= 200k) and of the processing stage (frames/s).

Usage: source tools/env.sh && python bench/bench_mocap_parser.py [--seconds 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming
from dmp_recognition.mocap.processing import FrameProcessor


def frames_mm(n_frames: int, n_markers: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1000, 2000, (n_markers, 3))
    return base[None] + rng.normal(0, 0.2, (n_frames, n_markers, 3))


def bench(fn, seconds: float) -> tuple[int, float]:
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        n += fn()
    return n, time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=2.0, help="duration of each measurement")
    args = p.parse_args()
    rows = []
    for m in (3, 32, 256):
        xyz = frames_mm(200, m)
        tcm, led = np.ones(m, dtype=int), np.arange(1, m + 1)
        a = AstrobeeFraming()
        datagrams = [a.encode(k / 30, tcm, led, xyz[k]) for k in range(200)]
        s = AsciiLineFraming()
        stream = b"".join(s.encode(k / 30, tcm, led, xyz[k]) for k in range(200))

        def run_astrobee(a=a, datagrams=datagrams):
            for d in datagrams:
                a.feed_datagram(d)
            return len(datagrams)

        def run_ascii(stream=stream):
            f = AsciiLineFraming()
            for i in range(0, len(stream), 4096):  # as a TCP stream arrives
                f.feed(stream[i : i + 4096])
            return 200

        for name, fn in (("astrobee (UDP float64)", run_astrobee), ("ascii (KU lines)", run_ascii)):
            n, dt = bench(fn, args.seconds)
            rows.append((name, m, n / dt, n * m / dt))
    cfg = load_config()
    proc = FrameProcessor(cfg)
    a = AstrobeeFraming()
    world = np.array([[0.1, -0.25, 0.95], [0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
    mm = cfg.calibration.to_device(world) / cfg.scale_to_m
    rng = np.random.default_rng(1)
    raws = [a.parse(a.encode(k / 30, [1, 1, 1], [1, 2, 3], mm + rng.normal(0, 0.2, mm.shape))) for k in range(300)]
    k = [0]

    def run_proc():
        for r in raws:
            k[0] += 1
            r.device_time = k[0] / 30
            proc.process(r, time.time())
        return len(raws)

    n, dt = bench(run_proc, args.seconds)
    print("| framing | markers/frame | frames/s | markers/s |")
    print("|---|---:|---:|---:|")
    for name, m, fps, mps in rows:
        print(f"| {name} | {m} | {fps:,.0f} | {mps:,.0f} |")
    print(f"| processing stage (hygiene, calibration, names) | 3 | {n / dt:,.0f} | {3 * n / dt:,.0f} |")


if __name__ == "__main__":
    main()
