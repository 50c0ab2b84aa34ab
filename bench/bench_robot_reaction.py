"""Benchmark: decision received -> first robot command issued, and -> head motion started; e-stop latency; the
full reaction's duration against the timeline of config/reactions.yaml.

Mock backend (in-process, wall clock): time from calling ``RobotController.on_decision`` to the first command in
the backend's command log, and to the first head command (the mock starts moving when commanded).
YARP backend against the fake iCub on loopback (text carrier over TCP): time to the first line written by the
client, to the first face command received by the fake emotionInterface, and to the head's ``set poss`` received
by the fake controlboard (head motion starts there); e-stop request (``RobotController.estop`` called while a
reaction runs) -> ``set stos`` received by the last controlboard (goal <= 20 ms median). Prints median, p99 and
max in milliseconds. Then one full reaction per class over YARP on a fake that moves at the reference speeds and
never reports ``get dons`` (done from the encoders): measured duration vs the YAML timeline (waited steps' move
times, holds, and the last part's arrival).

Usage: python bench/bench_robot_reaction.py [--n-mock 2000] [--n-yarp 200] [--n-estop 100] [--no-timeline]
"""

from __future__ import annotations

import argparse
import gc
import logging
import time

import numpy as np

from dmp_recognition.robot.clock import WallClock
from dmp_recognition.robot.config import build_controller, home_postures, load_config, part_specs
from dmp_recognition.robot.model import EVENT_ABORTED, EVENT_STARTED, DecisionInput
from dmp_recognition.testing.fake_yarp import FakeICub

CLASSES = [(b, o) for o in ("LO", "RO") for b in ("R", "D", "L")]
OBJ = {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)}


def _stats(ms) -> str:
    a = np.asarray(ms)
    return f"{np.median(a):8.3f} {np.percentile(a, 99):8.3f} {a.max():8.3f}"


def bench_mock(n: int) -> dict:
    cfg = load_config(overrides={"blinker": {"enabled": False}})
    ctl = build_controller(cfg, WallClock())
    first, head = [], []
    log = ctl.backend.command_log
    for i in range(n):
        b, o = CLASSES[i % 6]
        d = DecisionInput(b, o, OBJ[o], "world", i)
        log.clear()
        gc.disable()
        t0 = time.perf_counter()
        ev = ctl.on_decision(d)
        gc.enable()
        assert ev.kind == EVENT_STARTED, ev.reason
        ent = log.entries("sent")
        first.append((ent[0].perf - t0) * 1e3)
        head.append((next(e for e in ent if e.target == "head").perf - t0) * 1e3)
        ctl.executor.cancel(EVENT_ABORTED, "bench", ctl.clock.now(), open_eyes=False)
        ctl.tick()
    ctl.close()
    return {"decision -> first command (mock)": first, "decision -> head motion command (mock)": head}


def bench_yarp(n: int) -> dict:
    cfg0 = load_config()
    fake = FakeICub("/icubSim", home=home_postures(cfg0, part_specs(cfg0)))
    try:
        cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config()})
        ctl = build_controller(cfg, WallClock())
        ctl.arm()
        first, face, head = [], [], []
        log = ctl.backend.command_log
        for i in range(n):
            b, o = CLASSES[i % 6]
            ctl.tick()  # fresh state sample (as at the node's state rate)
            log.clear()
            n_face, n_head = len(fake.emotions.lines), len(fake.head.lines)
            t0 = time.perf_counter()
            ev = ctl.on_decision(DecisionInput(b, o, OBJ[o], "world", i))
            assert ev.kind == EVENT_STARTED, ev.reason
            first.append((log.entries("sent")[0].perf - t0) * 1e3)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                hl = fake.head.lines[n_head:]
                if any(x.startswith("set poss") for x in hl) and len(fake.emotions.lines) > n_face:
                    break
                time.sleep(0.0005)
            face.append((fake.emotions.line_times[n_face] - t0) * 1e3)
            k = next(k for k, x in enumerate(fake.head.lines[n_head:]) if x.startswith("set poss"))
            head.append((fake.head.line_times[n_head + k] - t0) * 1e3)
            ctl.executor.cancel(EVENT_ABORTED, "bench", ctl.clock.now(), open_eyes=False)
        ctl.close()
    finally:
        fake.close()
    return {
        "decision -> first command line sent (yarp)": first,
        "decision -> face command at robot (yarp)": face,
        "decision -> head set poss at robot (yarp)": head,
    }


def bench_estop(n: int) -> dict:
    """e-stop request -> ``set stos`` received by the last controlboard, while a reaction runs (YARP loopback)."""
    cfg0 = load_config()
    fake = FakeICub("/icubSim", home=home_postures(cfg0, part_specs(cfg0)), ramp=True)
    out = []
    try:
        cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config()})
        ctl = build_controller(cfg, WallClock())
        for i in range(n):
            ctl.arm()
            b, o = CLASSES[i % 6]
            ctl.tick()
            ev = ctl.on_decision(DecisionInput(b, o, OBJ[o], "world", i))
            assert ev.kind == EVENT_STARTED, ev.reason
            ctl.tick()
            n_head, n_arm = len(fake.head.stop_times), len(fake.right_arm.stop_times)
            t0 = time.perf_counter()
            ctl.estop("bench")
            assert ctl.estop_state.delivered
            deadline = time.monotonic() + 1.0
            while (
                len(fake.head.stop_times) <= n_head or len(fake.right_arm.stop_times) <= n_arm
            ) and time.monotonic() < deadline:
                time.sleep(0.0002)
            last = max(fake.head.stop_times[n_head], fake.right_arm.stop_times[n_arm])
            out.append((last - t0) * 1e3)
            ctl.reset()
        ctl.close()
    finally:
        fake.close()
    return {"e-stop request -> last part stopped (yarp)": out}


def yaml_timeline(plan) -> float:
    """Seconds the plan takes by its YAML durations: waited steps run in sequence, non-waited moves overlap, the
    reaction ends when the last part's move is done (moves take their keyframe duration)."""
    t, part_end = 0.0, {}
    for s in plan.steps:
        d = s.duration if s.kind in ("posture", "hold", "gaze") else 0.0
        if s.kind == "posture":
            part_end[s.part] = max(part_end.get(s.part, 0.0), t) + d
            if s.wait:
                t = part_end[s.part]
        elif s.wait and s.kind in ("hold", "gaze"):
            t += d
    return max([t, *part_end.values()])


def bench_timeline() -> list:
    """(class, measured s, YAML timeline s) of one full reaction per class over YARP, dons always 0."""
    cfg0 = load_config()
    rows = []
    with FakeICub("/icubSim", home=home_postures(cfg0, part_specs(cfg0)), ramp=True, dons_always_zero=True) as fake:
        cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config()})
        ctl = build_controller(cfg, WallClock())
        ctl.arm()
        for i, (b, o) in enumerate(CLASSES):
            d = DecisionInput(b, o, OBJ[o], "world", i)
            plan = ctl.reactions.plan(d, ctl.backend.has_gaze_controller)
            ctl.tick()
            t0 = time.monotonic()
            ev = ctl.on_decision(d)
            assert ev.kind == EVENT_STARTED, ev.reason
            while ctl.executor.busy and time.monotonic() - t0 < 30.0:
                ctl.tick()
                time.sleep(0.01)  # the node's 100 Hz loop
            last = ctl.events[-1]
            rows.append((f"{b}/{o}", time.monotonic() - t0, yaml_timeline(plan), last.kind_name))
        ctl.close()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n-mock", type=int, default=2000, help="decisions on the mock (default 2000)")
    ap.add_argument("--n-yarp", type=int, default=200, help="decisions over YARP loopback (default 200)")
    ap.add_argument("--n-estop", type=int, default=100, help="e-stops over YARP loopback (default 100)")
    ap.add_argument("--no-timeline", action="store_true", help="skip the full reactions (about 30 s)")
    args = ap.parse_args()
    logging.getLogger("dmp_recognition.robot").setLevel(logging.CRITICAL)  # the bench aborts every reaction
    res = bench_mock(args.n_mock)
    res.update(bench_yarp(args.n_yarp))
    res.update(bench_estop(args.n_estop))
    print(f"{'latency (ms)':44s} {'median':>8s} {'p99':>8s} {'max':>8s}   n")
    for k, v in res.items():
        print(f"{k:44s} {_stats(v)}   {len(v)}")
    med = float(np.median(res["decision -> first command (mock)"]))
    print(
        f"goal: decision -> first command <= 5 ms on the mock: {'met' if med <= 5.0 else 'NOT met'}"
        f" (median {med:.3f} ms)"
    )
    med = float(np.median(res["e-stop request -> last part stopped (yarp)"]))
    print(
        f"goal: e-stop request -> last part stopped <= 20 ms over YARP: {'met' if med <= 20.0 else 'NOT met'}"
        f" (median {med:.3f} ms)"
    )
    if not args.no_timeline:
        print(f"\n{'full reaction (yarp, dons always 0)':36s} {'measured s':>10s} {'YAML s':>8s} {'excess s':>9s}  end")
        for name, got, want, end in bench_timeline():
            print(f"{name:36s} {got:10.3f} {want:8.3f} {got - want:9.3f}  {end}")


if __name__ == "__main__":
    main()
