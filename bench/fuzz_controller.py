"""Fuzz the controller's decision input: random and malformed decisions, interleaved with ticks, e-stops, resets,
arming and manual trajectories, on the mock iCub with a simulated clock.

Every input goes through ``RobotController.on_decision`` (or the other entry points); a *crash* is any exception
escaping it, a *hang* an input that takes longer than ``--hang`` seconds of wall time, a *violation* a command the
mock received outside the allowed joint range (limits and envelope), a reaction or gaze target outside the
workspace, a mechanical limit hit, or a motion command while the e-stop was latched. Prints inputs, crashes, hangs,
violations, peak-RSS growth (MiB; whole run and its second half: bounded logs fill up first) and inputs per second.

Usage: python bench/fuzz_controller.py [--inputs 1000000] [--seconds 600] [--seed 0] [--hang 1.0]
Exit status 1 when a crash, hang or violation was found.
"""

from __future__ import annotations

import argparse
import logging
import math
import random
import resource
import sys
import time
import traceback

import numpy as np

from dmp_recognition.robot.clock import SimClock
from dmp_recognition.robot.config import build_controller, load_config
from dmp_recognition.robot.errors import CommandRefused
from dmp_recognition.robot.model import EVENT_STARTED, DecisionInput

BEHAVIOURS = ["R", "D", "L", "", "X", "r", "RR", "\x00", "é" * 3, "R" * 100]
OBJECTS = ["LO", "RO", "", "MO", "lo", "LO ", "\n", "O" * 100]
FRAMES = ["world", "", "map", "world" * 20, "\udcff"]
SPECIAL = [0.0, -0.0, 1e-300, 1e308, -1e308, math.inf, -math.inf, math.nan, 1e6, -1e6, 50.0, 0.45, 1.15]


def rss_mib() -> float:
    """Peak resident set size of this process, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class Checker:
    """Wraps the mock's move/look_at to check every command against the safety limits and the e-stop latch."""

    def __init__(self, ctl):
        self.ctl = ctl
        self.violations: list = []
        b = ctl.backend
        self._move, self._look = b.move, b.look_at
        b.move = self.move
        b.look_at = self.look_at
        ctl.add_event_listener(self.event)

    def _outside(self, point) -> bool:
        ws = self.ctl.reactions.gaze_workspace
        p = np.asarray(point, float)
        return not np.all(np.isfinite(p)) or (ws is not None and (np.any(p < ws[0]) or np.any(p > ws[1])))

    def event(self, ev):
        if ev.kind == EVENT_STARTED and (ev.target_point is None or self._outside(ev.target_point)):
            self.violations.append(f"reaction started for target {ev.target_point} outside the workspace")

    def look_at(self, point):
        if self._outside(point):
            self.violations.append(f"gaze command {point} outside the workspace")
        return self._look(point)

    def move(self, part, targets, speeds):
        ctl = self.ctl
        t = np.asarray(targets, float)
        lo, hi = ctl.limits.lower(part), ctl.limits.upper(part)
        if ctl.estop_state.active:
            self.violations.append(f"{part} move while the e-stop is latched")
        if not np.all(np.isfinite(t)) or np.any(t < lo - 1e-6) or np.any(t > hi + 1e-6):
            self.violations.append(f"{part} target {np.round(t, 2).tolist()} outside the allowed range")
        if np.any(np.abs(speeds) > ctl.limits.max_speed(part) + 1e-6):
            self.violations.append(f"{part} speed above the limit")
        return self._move(part, targets, speeds)


def random_value(rng: random.Random):
    """Any value at all, for the malformed fields."""
    k = rng.randrange(8)
    return [
        None,
        rng.random(),
        rng.randrange(-(10**12), 10**12),
        "x" * rng.randrange(200),
        [1, 2],
        {"a": 1},
        True,
        b"LO",
    ][k]


def random_decision(rng: random.Random):
    """A random, sometimes malformed, decision."""
    if rng.random() < 0.02:
        return random_value(rng)
    beh = rng.choice(BEHAVIOURS[:3]) if rng.random() < 0.7 else rng.choice(BEHAVIOURS)
    obj = rng.choice(OBJECTS[:2]) if rng.random() < 0.7 else rng.choice(OBJECTS)
    r = rng.random()
    if r < 0.4:
        pos = (0.45 + rng.gauss(0, 0.05), rng.choice((0.17, -0.17)) + rng.gauss(0, 0.05), 1.15 + rng.gauss(0, 0.05))
    elif r < 0.6:
        pos = tuple(rng.choice(SPECIAL) for _ in range(3))
    elif r < 0.75:
        pos = tuple(rng.uniform(-5, 5) for _ in range(3))
    elif r < 0.8:
        pos = None
    else:
        pos = tuple(rng.uniform(-1e3, 1e3) for _ in range(rng.choice((0, 1, 2, 3, 4))))
    frame = rng.choice(FRAMES[:2]) if rng.random() < 0.9 else rng.choice(FRAMES)
    episode = rng.randrange(0, 2**31) if rng.random() < 0.95 else random_value(rng)
    d = DecisionInput(beh, obj, pos, frame, episode)
    if rng.random() < 0.03:
        setattr(d, rng.choice(["behaviour", "object", "frame_id", "position"]), random_value(rng))
    return d


def make(seed: int):
    """(controller, clock, checker) on the mock with a simulated clock, armed."""
    clock = SimClock()
    cfg = load_config(overrides={"blinker": {"enabled": True, "seed": seed}})
    ctl = build_controller(cfg, clock)
    return ctl, clock, Checker(ctl)


def step(ctl, clock, rng: random.Random) -> None:
    """One fuzz input: mostly a decision, sometimes time passing, an e-stop, reset+arm or a manual trajectory."""
    r = rng.random()
    if r < 0.70:
        ctl.on_decision(random_decision(rng))
    elif r < 0.93:
        for _ in range(rng.randrange(1, 20)):
            clock.advance(rng.choice((0.001, 0.01, 0.05)))
            ctl.tick()
    elif r < 0.95:
        ctl.estop("fuzz")
    elif r < 0.985:
        ctl.reset()
        ctl.arm()
    else:
        part = rng.choice(("head", "right_arm"))
        names = list(ctl.backend.spec(part).joints[: rng.randrange(1, 4)])
        pts = [([rng.uniform(-200, 200) for _ in names], rng.uniform(-1, 3)) for _ in range(rng.randrange(0, 3))]
        try:
            ctl.command_trajectory(part, names, pts)
        except CommandRefused:
            pass


def run(inputs: int, seconds: float, seed: int, hang: float = 1.0, quiet: bool = False) -> dict:
    """Run the fuzzer; returns counts (inputs, crashes, hangs, violations, rss growth MiB, rate)."""
    logging.getLogger("dmp_recognition").setLevel(logging.CRITICAL)
    rng = random.Random(seed)
    ctl, clock, chk = make(seed)
    rss0 = rss_mib()
    crashes, hangs, first_crash = 0, 0, ""
    samples: list = []  # peak RSS every 2000 inputs
    t_start = time.monotonic()
    n = 0
    while n < inputs and time.monotonic() - t_start < seconds:
        t0 = time.monotonic()
        try:
            step(ctl, clock, rng)
        except Exception:  # noqa: BLE001 - counting crashes is the point
            crashes += 1
            if not first_crash:
                first_crash = traceback.format_exc()
        if time.monotonic() - t0 > hang:
            hangs += 1
        n += 1
        if n % 2000 == 0:
            samples.append(rss_mib())
    elapsed = time.monotonic() - t_start
    half = samples[len(samples) // 2] if samples else rss0
    out = {
        "inputs": n,
        "crashes": crashes,
        "hangs": hangs,
        "violations": len(chk.violations),
        "limit_hits": int(sum(j.limit_hits for j in getattr(ctl.backend, "_joints", {}).values())),
        "rss_growth_mib": round(rss_mib() - rss0, 1),
        "rss_growth_2nd_half_mib": round(rss_mib() - half, 1),
        "inputs_per_s": round(n / max(elapsed, 1e-9)),
        "seconds": round(elapsed, 1),
        "first_crash": first_crash,
        "first_violation": (chk.violations or [""])[0],
    }
    ctl.close()
    return out


def main(argv=None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description="Fuzz the iCub controller's decision input (mock, simulated clock).")
    ap.add_argument("--inputs", type=int, default=1_000_000, help="number of inputs (default 1,000,000)")
    ap.add_argument("--seconds", type=float, default=600.0, help="wall-time bound, seconds (default 600)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--hang", type=float, default=1.0, help="an input slower than this many seconds is a hang")
    args = ap.parse_args(argv)
    if args.inputs < 1 or not args.seconds > 0:
        ap.error("--inputs must be >= 1 and --seconds > 0")
    res = run(args.inputs, args.seconds, args.seed, args.hang)
    print(
        f"inputs {res['inputs']}  crashes {res['crashes']}  hangs {res['hangs']}  violations {res['violations']}  "
        f"limit hits {res['limit_hits']}  RSS growth {res['rss_growth_mib']} MiB "
        f"({res['rss_growth_2nd_half_mib']} MiB in the second half)  "
        f"{res['inputs_per_s']} inputs/s  {res['seconds']} s"
    )
    if res["first_crash"]:
        print("first crash:\n" + res["first_crash"], file=sys.stderr)
    if res["first_violation"]:
        print("first violation: " + res["first_violation"], file=sys.stderr)
    return 1 if res["crashes"] or res["hangs"] or res["violations"] or res["limit_hits"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
