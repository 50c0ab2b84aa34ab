#!/usr/bin/env python3
"""Core benchmarks: per-frame update latency (6 and ~1,000 hypotheses), batched rollout of ~1,000
hypotheses over 3 s, training time for 180 demonstrations, and the whole reproduction.

Run: ``source tools/env.sh && python bench/bench_core.py [--skip-reproduction]``. Prints one line per figure.
``--rates-only`` prints only the accuracy of paper mode and the recommended mode on the same test trials
resampled to 30, 60, 100 and 120 Hz (every second test trial of the generated set, shipped models; ~30 s).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def update_latency(lib, n_objects: int, frames: int = 3000) -> tuple[float, float, int]:
    """Median and p99 of OnlineRecognizer.update (microseconds) with m x n_objects hypotheses."""
    from dmp_recognition.recognition import OnlineRecognizer

    rng = np.random.default_rng(0)
    objects = {f"o{j}": np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.2, 3) for j in range(n_objects)}
    rec = OnlineRecognizer(lib, threshold=math.inf)
    x0 = np.array([0.1, -0.25, 0.95])
    times = []
    for _rep in range(frames // 30):
        rec.start(0.0, x0, objects, np.array([0.1, 0.02, 0.05]))
        for k in range(1, 31):
            x = x0 + 0.01 * k
            t0 = time.perf_counter()
            rec.update(k / 30, x)
            times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99)), len(lib.behaviours_) * n_objects


def rollout_time(lib, n_objects: int, horizon_s: float = 3.0, reps: int = 10) -> tuple[float, int]:
    """Median wall time (ms) of one batched rollout of m x n_objects hypotheses over ``horizon_s``."""
    rng = np.random.default_rng(1)
    goals = np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.2, (n_objects, 3))
    steps = int(round(horizon_s * 30))
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        lib.simulate(np.array([0.1, -0.25, 0.95]), np.array([0.1, 0.0, 0.05]), goals, steps, 1 / 30)
        out.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(out)), len(lib.behaviours_) * n_objects


def rate_accuracy(rates=(30.0, 60.0, 100.0, 120.0)) -> None:
    """A, E (all) at the mode's threshold and accuracy forced at 100 % of the same trials at every rate."""
    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.evaluation.comparison import mode_records
    from dmp_recognition.evaluation.metrics import forced_accuracy, summarise
    from dmp_recognition.evaluation.stress import resample_rate
    from dmp_recognition.recognition.modes import make_recognizer, recommended

    trials = generate_reaching(seed=2010).test[::2]
    mode, params = recommended()
    th = params.pop("threshold")
    for label, model, m, kw, threshold in (
        ("paper", "model_reaching", "paper", {}, 1.9),
        ("recommended", "model_reaching_ft", mode, params, th),
    ):
        lib = BehaviourLibrary.load(ROOT / "test" / "data" / model)
        for rate in rates:
            at = trials if rate == 30.0 else [resample_rate(t, rate) for t in trials]
            recs = mode_records(make_recognizer(lib, m, rate_hz=rate, threshold=math.inf, **kw), at)
            s = summarise(recs, threshold)
            print(
                f"{label:11s} {rate:5.0f} Hz, {len(at)} trials, threshold {threshold}: "
                f"A {100 * s['accuracy']:.1f} %, E (all) {100 * s['earliness_all']:.1f} %, "
                f"forced at 100 % {100 * forced_accuracy(recs)[1.0]:.1f} %"
            )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--skip-reproduction", action="store_true", help="skip timing the whole reproduction")
    p.add_argument("--rates-only", action="store_true", help="only the accuracy at 30, 60, 100 and 120 Hz")
    a = p.parse_args()
    if a.rates_only:
        rate_accuracy()
        return 0
    import torch

    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.dmp.library import BehaviourLibrary, demonstrations_from_trials

    print(f"torch threads: {torch.get_num_threads()}")
    ts = generate_reaching(seed=2010)
    t0 = time.perf_counter()
    lib = BehaviourLibrary(progress=False).fit(demonstrations_from_trials(ts.train))
    print(f"training, {len(ts.train)} demonstrations, 3 behaviours: {time.perf_counter() - t0:.1f} s (goal <= 30 s)")
    med, p99, h = update_latency(lib, 2)
    print(f"per-frame update, {h} hypotheses: median {med:.1f} us, p99 {p99:.1f} us (goal <= 20 us)")
    med, p99, h = update_latency(lib, 334, frames=600)
    print(f"per-frame update, {h} hypotheses: median {med:.1f} us, p99 {p99:.1f} us (goal <= 1 ms)")
    ms, h = rollout_time(lib, 334)
    print(f"batched rollout, {h} hypotheses, 3 s horizon (90 frames, RK4): median {ms:.1f} ms (goal <= 50 ms)")
    ms, h = rollout_time(lib, 2, reps=50)
    print(f"batched rollout, {h} hypotheses, 3 s horizon: median {ms:.2f} ms (episode start cost)")
    if not a.skip_reproduction:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "dmp_recognition.cli.reproduce",
                    "--out",
                    f"{tmp}/out",
                    "--models",
                    f"{tmp}/models",
                    "--quiet",
                ],
                check=True,
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            print(
                f"whole reproduction (train reaching + LASA, evaluate, figures): "
                f"{time.perf_counter() - t0:.0f} s (goal <= 180 s)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
