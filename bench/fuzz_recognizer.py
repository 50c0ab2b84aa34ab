#!/usr/bin/env python3
"""Fuzz the recognizer pipeline: random and malformed marker frames into RecognizerPipeline.process.

Inputs are a plausible stream (reaches from rest to either object and back, 30 Hz) of which most frames are
mutated: NaN / inf / huge / tiny positions of the wrist or the objects, time jumps forward (up to 1e308 s) and
back, duplicates, kHz bursts, NaN times, unknown or unnamed markers, wrong statuses, sequence jumps, impossible
driver times, and encoded messages with flipped, truncated or appended bytes. Each input is one ``process`` call
followed by the ROS messages the node would publish for it (built and serialised); an exception escaping either
is a crash, a call longer than ``--hang-ms`` a hang. Prints inputs, crashes, hangs, the slowest call and the RSS
growth (after a warm-up), and exits 1 when any crash or hang was seen.

Usage: source tools/env.sh && python bench/fuzz_recognizer.py [--inputs 1000000] [--seconds 600] [--seed 0]
       python bench/fuzz_recognizer.py --time-jumps    # cost of one frame far in the future during an episode
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import traceback
from collections import Counter

import numpy as np

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.paths import share_path
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.ros.recognizer_pipeline import RecognizerPipeline
from dmp_recognition.testing.recognizer_testing import frame_message

MODEL = "test/data/model_reaching"
RATE_HZ = 30.0
LO, RO = np.array([0.45, 0.17, 1.15]), np.array([0.45, -0.17, 1.15])
REST = np.array([0.1, -0.25, 0.95])
WARMUP_INPUTS = 1_000  # RSS growth is measured from here (model, rollouts and numpy buffers allocated)
T0_US = 1_700_000_000_000_000
BAD_NUMBERS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e9, -1e9, 1e6, 50.0, -50.0, 1e-300, 0.0)
TIME_JUMPS = (1e-4, 2e-4, 0.5, 2.0, 1e4, 1e7, 1e12, 1e308, -0.01, -5.0, -1e7)


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError):
        return 0.0


def reach_path(rng: np.random.Generator) -> list:
    """One plausible motion: 1 s rest, a minimum-jerk reach of 0.8-1.5 s to near an object, 1 s rest (metres)."""
    goal = (LO if rng.random() < 0.5 else RO) + rng.normal(0.0, 0.03, 3)
    n = int(rng.uniform(0.8, 1.5) * RATE_HZ)
    s = np.linspace(0.0, 1.0, n)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    rest = [REST + rng.normal(0.0, 0.0005, 3) for _ in range(int(RATE_HZ))]
    move = [REST + (goal - REST) * b + rng.normal(0.0, 0.0005, 3) for b in blend]
    back = [goal + rng.normal(0.0, 0.0005, 3) for _ in range(int(RATE_HZ))]
    return rest + move + back


class Inputs:
    """Endless stream of encoded marker_frame_t messages, most of them mutated (see the module docstring)."""

    def __init__(self, seed: int, mutation_rate: float = 0.3) -> None:
        self.rng = np.random.default_rng(seed)
        self.mutation_rate = mutation_rate
        self.t = 0.0
        self.seq = 0
        self.path: list = []
        self.kinds: Counter = Counter()

    def _markers(self) -> dict:
        if not self.path:
            self.path = reach_path(self.rng)
        return {"wrist": self.path.pop(0).copy(), "LO": LO.copy(), "RO": RO.copy()}

    def _mutate_markers(self, markers: dict, kind: str) -> None:
        rng = self.rng
        if kind in ("wrist", "LO", "RO"):
            markers[kind][rng.integers(3)] = BAD_NUMBERS[rng.integers(len(BAD_NUMBERS))]
        elif kind == "wrist_all":
            markers["wrist"][:] = BAD_NUMBERS[rng.integers(len(BAD_NUMBERS))]
        elif kind == "teleport":
            markers["wrist"] = rng.uniform(-3.0, 3.0, 3)
        elif kind == "unknown":
            for i in range(int(rng.integers(1, 40))):
                markers[f"intruder{i}"] = rng.normal(0.0, 1e3, 3)
        elif kind == "drop":
            markers.pop(("wrist", "LO", "RO")[rng.integers(3)], None)

    def _message(self, kind: str):
        rng = self.rng
        markers = self._markers()
        self._mutate_markers(markers, kind)
        dt = 1.0 / RATE_HZ
        if kind == "time":
            dt = TIME_JUMPS[rng.integers(len(TIME_JUMPS))]
        elif kind == "burst":
            dt = 1.0 / rng.choice([1000.0, 5000.0])
        elif kind == "duplicate":
            dt = 0.0
        t = self.t + dt
        self.t = t if math.isfinite(t) and abs(t) < 1e300 else 0.0
        device_time = math.nan if kind == "nan_time" else t
        self.seq += int(rng.integers(-5, 50)) if kind == "sequence" else 1
        utime = T0_US + int(min(max(self.t, -1e6), 1e9) * 1e6)
        msg = frame_message(self.seq, utime, device_time, markers)
        if kind == "status":
            msg.status = [int(rng.integers(-128, 128)) for _ in msg.status]
            msg.visible = [bool(rng.integers(2)) for _ in msg.visible]
        elif kind == "names":
            msg.name = ["" if rng.random() < 0.5 else n for n in msg.name]
        elif kind == "nonfinite_utime":
            msg.utime = int(rng.choice([0, -1, 2**63 - 1, -(2**63)]))
        return msg

    def next(self) -> bytes:
        """The next input (encoded message bytes, possibly corrupted)."""
        rng = self.rng
        kind = "valid"
        if rng.random() < self.mutation_rate:
            kind = (
                "wrist",
                "LO",
                "RO",
                "wrist_all",
                "teleport",
                "unknown",
                "drop",
                "time",
                "burst",
                "duplicate",
                "nan_time",
                "sequence",
                "status",
                "names",
                "nonfinite_utime",
                "flip",
                "truncate",
                "append",
                "garbage",
            )[rng.integers(19)]
        self.kinds[kind] += 1
        if kind == "garbage":
            return rng.bytes(int(rng.integers(0, 200)))
        data = bytearray(self._message("valid" if kind in ("flip", "truncate", "append") else kind).encode())
        if kind == "flip":
            for _ in range(int(rng.integers(1, 8))):
                data[int(rng.integers(len(data)))] = int(rng.integers(256))
        elif kind == "truncate":
            data = data[: int(rng.integers(len(data)))]
        elif kind == "append":
            data += rng.bytes(int(rng.integers(1, 64)))
        return bytes(data)


def build_pipeline() -> RecognizerPipeline:
    """The node's pipeline with the shipped parameters and the shipped reaching model."""
    params = load_params({"model_path": MODEL})
    library = BehaviourLibrary.load(share_path(MODEL))
    return RecognizerPipeline(params, library, make_recognizer)


def publishable(out) -> None:
    """Build and serialise the ROS messages the node would publish for ``out`` (raises what publishing would)."""
    import io

    from dmp_recognition.ros import recognizer_messages as rm

    if out.frame is None:
        return
    msgs = [rm.marker_frame_msg(out)]
    if out.processed:
        msgs.append(rm.signals_msg(out, "paper"))
    if out.decision is not None:
        msgs.append(rm.decision_msg(out, "paper"))
    for m in msgs:
        m.serialize(io.BytesIO())


def run(
    inputs: int, seconds: float | None, seed: int, hang_ms: float = 1000.0, quiet: bool = False, messages: bool = True
) -> dict:
    """Feed up to ``inputs`` inputs for at most ``seconds`` (None: no limit); returns the counts. With
    ``messages`` every output is also turned into the node's ROS messages and serialised."""
    pipe = build_pipeline()
    gen = Inputs(seed)
    crashes, hangs, slowest, examples = 0, 0, 0.0, []
    rss_start = rss_end = rss_mb()
    start = time.perf_counter()
    n = 0
    while n < inputs and (seconds is None or time.perf_counter() - start < seconds):
        data = gen.next()
        t0 = time.perf_counter()
        try:
            out = pipe.process(data, receive_time=1.7e9 + n / RATE_HZ)
            if messages:
                publishable(out)
        except Exception:  # noqa: BLE001 - every escaping exception is what the fuzzer looks for
            crashes += 1
            if len(examples) < 5:
                examples.append(traceback.format_exc(limit=3).strip().splitlines()[-1])
        took = time.perf_counter() - t0
        slowest = max(slowest, took)
        if took * 1e3 > hang_ms:
            hangs += 1
        n += 1
        if n == WARMUP_INPUTS:
            rss_start = rss_mb()
    rss_end = rss_mb()
    elapsed = time.perf_counter() - start
    c = pipe.counters
    result = {
        "inputs": n,
        "crashes": crashes,
        "hangs": hangs,
        "seconds": elapsed,
        "slowest_ms": slowest * 1e3,
        "rss_start_mb": rss_start,
        "rss_growth_mb": rss_end - rss_start if n > WARMUP_INPUTS else 0.0,
        "episodes": c.episodes,
        "decisions": c.decisions,
        "undecodable": c.undecodable,
        "time_jumps": c.time_jumps,
        "implausible": c.outside_workspace
        + c.implausible_speed
        + c.implausible_acceleration
        + c.implausible_interval
        + c.object_outside_workspace,
        "internal_errors": c.internal_errors,
        "examples": examples,
        "kinds": dict(gen.kinds),
    }
    if not quiet:
        print(
            f"inputs {n}  crashes {crashes}  hangs {hangs} (> {hang_ms:g} ms)  slowest {slowest * 1e3:.1f} ms  "
            f"RSS growth {result['rss_growth_mb']:+.1f} MB (from {rss_start:.0f} MB after {WARMUP_INPUTS} "
            f"inputs)  {elapsed:.1f} s ({n / max(elapsed, 1e-9):.0f} inputs/s)"
        )
        print(
            f"pipeline: {c.episodes} episodes, {c.decisions} decisions, {c.undecodable} undecodable, "
            f"{c.time_jumps} time jumps, {result['implausible']} implausible, {c.episode_errors} episode errors"
        )
        for line in examples:
            print(f"crash: {line}")
    return result


def time_jumps(quiet: bool = False) -> list:
    """Time to process one frame that jumps 1e4, 1e7 and 1e12 s forward in the middle of an episode, with and
    without ``input.max_frame_gap``; returns ``(jump s, max_frame_gap, ms, events)`` rows."""
    library = BehaviourLibrary.load(share_path(MODEL))
    rows = []
    for jump in (1e4, 1e7, 1e12):
        for gap in (1.0, None):
            params = load_params({"model_path": MODEL, "upsilon": math.inf, "input": {"max_frame_gap": gap}})
            pipe = RecognizerPipeline(params, library, make_recognizer)
            path, k = reach_path(np.random.default_rng(0)), 0
            while pipe.phase != "observing" or k < 40:
                markers = {"wrist": path[k], "LO": LO, "RO": RO}
                pipe.process(frame_message(k, T0_US + k * 33_333, k / RATE_HZ, markers).encode())
                k += 1
            msg = frame_message(k, T0_US + k * 33_333, k / RATE_HZ + jump, {"wrist": path[k], "LO": LO, "RO": RO})
            t0 = time.perf_counter()
            out = pipe.process(msg.encode())
            ms = (time.perf_counter() - t0) * 1e3
            rows.append((jump, gap, ms, out.events))
            if not quiet:
                print(
                    f"jump {jump:g} s forward during an episode, max_frame_gap {gap}: {ms:.2f} ms "
                    f"(events {out.events}, phase after: {out.phase})"
                )
    return rows


def main(argv: list | None = None) -> int:
    """Command line; returns 1 when a crash or a hang was seen."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--inputs", type=int, default=1_000_000, help="inputs to feed (default: 1,000,000)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this many seconds (default: no limit)")
    p.add_argument("--seed", type=int, default=0, help="seed of the input generator (default: 0)")
    p.add_argument("--hang-ms", type=float, default=1000.0, help="a call longer than this is a hang (default: 1000)")
    p.add_argument(
        "--time-jumps",
        action="store_true",
        help="only measure one frame jumping 1e4 / 1e7 / 1e12 s forward during an episode",
    )
    p.add_argument(
        "--no-messages",
        action="store_true",
        help="do not build and serialise the ROS messages of each output (pipeline only)",
    )
    a = p.parse_args(argv)
    if a.time_jumps:
        time_jumps()
        return 0
    if a.inputs < 1 or (a.seconds is not None and not a.seconds > 0) or not a.hang_ms > 0:
        p.error("--inputs must be >= 1, --seconds and --hang-ms > 0")
    r = run(a.inputs, a.seconds, a.seed, a.hang_ms, messages=not a.no_messages)
    return 1 if r["crashes"] or r["hangs"] else 0


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main())
