"""End-to-end latency of the recognizer node: LCM publish of a marker frame -> ROS message received.

Starts a ROS master on a free port and ``scripts/recognizer_node`` (shipped model, private LCM URL), publishes
the test trials of the generated reaching set as ``marker_frame_t`` at 30 Hz and at 300 Hz (the set generated at
that rate), and measures for every frame the time from ``lcm.publish`` to the arrival of its
``~signals`` message in a subscriber of this process (same host clock: the frame's ``utime`` is its publish time
and the node stamps messages with it), and the same for each ``~decision``. Reports median / p99 / max, the
messages lost, the node's queue high-water mark (from ``/diagnostics``) and the drift of the latency from the
first to the last fifth of the run (backlog growth shows as a rising latency and a growing queue).

Goal: median <= 2 ms and p99 <= 10 ms, no backlog growth at either rate.

    source tools/env.sh && python bench/bench_ros_latency.py [--trials 12] [--rates 30 300]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from dmp_recognition.testing import recognizer_testing as rt
from dmp_recognition.testing.mocap import unique_lcm_url

ROOT = Path(__file__).resolve().parents[1]

CHANNEL = "VZ4000_FRAMES"
GOAL_MEDIAN_MS, GOAL_P99_MS = 2.0, 10.0
SETTLE_S = 1.5  # after the last frame, time for the last messages to arrive
STARTUP_S = 60.0  # longest node start-up


def trial_stream(rate_hz: float, n_trials: int) -> list:
    """Frames (device time, markers) of the first ``n_trials`` test trials generated at ``rate_hz``."""
    from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
    from dmp_recognition.ros.bridge_demo import interleave

    ts = generate_reaching(ReachingParameters(rate_hz=rate_hz), seed=2010)
    return rt.stream_frames(interleave(ts.test)[:n_trials], rate_hz=rate_hz)


def stats(ms: np.ndarray) -> dict:
    """median / p99 / max of latencies in ms."""
    if ms.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def run_rate(rate_hz: float, n_trials: int, extra: dict | None = None) -> dict:
    """One node, one rate: publish the stream, collect latencies."""
    import lcm
    import rosparam
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    from dmp_recognition.msg import Decision, RecognitionSignals

    frames = trial_stream(rate_hz, n_trials)
    url = unique_lcm_url()
    scale = rate_hz / 30.0
    params = {
        "model_path": str(ROOT / "test/data/model_reaching"),
        "input": {"lcm_url": url, "status_channel": "", "expected_rate_hz": rate_hz, "queue_size": 100000},
        # same time constants at every rate: onset confirmation 0.1 s, velocity fit over 0.17 s
        "segmentation": {
            "confirm_frames": max(3, int(round(3 * scale))),
            "velocity_window": max(5, int(round(5 * scale))),
        },
        "output": {"stamp_source": "host"},
    }
    params.update(extra or {})
    name = f"recognizer_{int(rate_hz)}"
    rosparam.upload_params(f"/{name}", params)
    node_log = open(os.path.join(tempfile.gettempdir(), f"bench_ros_latency_{name}.log"), "w")  # noqa: SIM115
    node = subprocess.Popen(
        [str(ROOT / "scripts/recognizer_node"), f"__name:={name}"],
        stdout=node_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    sig_lat: list = []
    dec_lat: list = []
    diag_hw = [0]
    lock = threading.Lock()

    def on_signals(m):
        now = time.time()
        with lock:
            sig_lat.append((m.header.stamp.to_nsec() // 1000, now))

    def on_decision(m):
        now = time.time()
        with lock:
            dec_lat.append((m.header.stamp.to_nsec() // 1000, now))

    def on_diag(m):
        for s in m.status:
            if s.name == f"{name}: latency":
                for kv in s.values:
                    if kv.key == "Queue high water":
                        diag_hw[0] = max(diag_hw[0], int(kv.value))

    subs = [
        rospy.Subscriber(f"/{name}/signals", RecognitionSignals, on_signals, queue_size=100000, tcp_nodelay=True),
        rospy.Subscriber(f"/{name}/decision", Decision, on_decision, queue_size=1000, tcp_nodelay=True),
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=100),
    ]
    try:
        rospy.wait_for_service(f"/{name}/reset", timeout=STARTUP_S)
        deadline = time.monotonic() + 10.0
        while (subs[0].get_num_connections() < 1 or subs[1].get_num_connections() < 1) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        lc = lcm.LCM(url)
        period = 1.0 / rate_hz
        sent_utimes = []
        t0 = time.perf_counter() + 0.2
        for k, f in enumerate(frames):
            left = t0 + k * period - time.perf_counter()
            if left > 0:
                time.sleep(left)  # sleeping (not spinning) leaves the GIL to this process' ROS receive threads
            utime = int(time.time() * 1e6)
            lc.publish(CHANNEL, rt.frame_message(k, utime, f.device_time, f.markers).encode())
            sent_utimes.append(utime)
        time.sleep(SETTLE_S)
    finally:
        for s in subs:
            s.unregister()
        node.terminate()
        try:
            node.wait(10)
        except subprocess.TimeoutExpired:
            node.kill()
        node_log.close()
    with lock:
        sig = list(sig_lat)
        dec = list(dec_lat)
    sent = set(sent_utimes)
    sig_ms = np.array([(now - us * 1e-6) * 1e3 for us, now in sig if us in sent])
    dec_ms = np.array([(now - us * 1e-6) * 1e3 for us, now in dec if us in sent])
    fifth = max(1, sig_ms.size // 5)
    return {
        "rate": rate_hz,
        "frames": len(frames),
        "signals": int(sig_ms.size),
        "decisions": int(dec_ms.size),
        "sig": stats(sig_ms),
        "dec": stats(dec_ms),
        "queue_high_water": diag_hw[0],
        "drift_ms": float(np.median(sig_ms[-fifth:]) - np.median(sig_ms[:fifth])) if sig_ms.size else float("nan"),
        "duration_s": len(frames) / rate_hz,
    }


def main(argv: list | None = None) -> int:
    """Run the benchmark and print a table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=12, help="test trials streamed per rate (default 12)")
    p.add_argument("--rates", type=float, nargs="+", default=[30.0, 300.0], help="input rates, Hz")
    p.add_argument("--horizon", type=float, default=None, help="rollout_horizon parameter, s (default: config)")
    args = p.parse_args(argv)
    import rospy

    rows = []
    with rt.RosMaster():
        rospy.init_node("bench_ros_latency", anonymous=True, disable_signals=True)
        for rate in args.rates:
            print(f"[bench] {rate:g} Hz: streaming {args.trials} trials ...", flush=True)
            extra = {} if args.horizon is None else {"rollout_horizon": args.horizon}
            rows.append(run_rate(rate, args.trials, extra))
        rospy.signal_shutdown("done")
    print()
    print(
        "| input | frames | signals recv. | signals median / p99 / max (ms) | decisions | decision median / p99 / "
        "max (ms) | queue high water | latency drift (ms) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    ok = True
    for r in rows:
        s, d = r["sig"], r["dec"]
        print(
            f"| {r['rate']:g} Hz | {r['frames']} | {r['signals']} | {s['median']:.2f} / {s['p99']:.2f} / "
            f"{s['max']:.2f} | {r['decisions']} | {d['median']:.2f} / {d['p99']:.2f} / {d['max']:.2f} | "
            f"{r['queue_high_water']} | {r['drift_ms']:+.2f} |"
        )
        ok &= s["median"] <= GOAL_MEDIAN_MS and s["p99"] <= GOAL_P99_MS and r["signals"] == r["frames"]
    print(
        f"\ngoal: median <= {GOAL_MEDIAN_MS:g} ms, p99 <= {GOAL_P99_MS:g} ms, every frame answered: "
        f"{'met' if ok else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
