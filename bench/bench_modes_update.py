"""Per-frame update cost of the recognizer modes (6 hypotheses: the reaching library on its 2 objects; 1,002: the
same library on 334 objects). Prints microseconds per update (median of ``--repeats`` runs).

    python bench/bench_modes_update.py                 # single-threaded BLAS (the default here, see below)
    python bench/bench_modes_update.py --blas-threads 0  # BLAS's own default thread count
    python bench/bench_modes_update.py --horizons 3 --rates 30 120 --only "tempo-shared midpoint" --clock cpu
    python bench/bench_modes_update.py --horizons 3 --only "fused" --profile  # where the time goes
    python bench/bench_modes_update.py --horizons 3 --only fused --model build/models/width/reaching_2010_h16

``--rates``: the stream's frame rate; every mode is built for it by the factory (a horizon of H frames at the
model's 30 Hz becomes H x rate / 30 frames), so the per-frame cost grows with the rate.

The network products are small (at most ~3,000 x 32 x 32 per behaviour): multi-threaded OpenBLAS (numpy) or
OpenMP (torch, which evaluates the forcing networks from 128 states per behaviour) only adds synchronisation,
and on a loaded 2-core machine spinning threads make the batched products 3-30x slower. The bench therefore
sets OPENBLAS_NUM_THREADS=1 and OMP_NUM_THREADS=1 before numpy and torch are imported unless told otherwise;
the recognizer node runs with the same environment (scripts/recognizer_node).
"""

import argparse
import math
import os
import sys
import time
from pathlib import Path


def _args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--blas-threads", type=int, default=1, help="BLAS threads (0 = library default; default 1)")
    p.add_argument("--repeats", type=int, default=5, help="runs per figure; the median is printed (default 5)")
    p.add_argument("--horizons", type=int, nargs="+", default=[3, 5, 10], help="horizons H (default 3 5 10)")
    p.add_argument("--rates", type=float, nargs="+", default=[30.0], help="stream rates, Hz (default 30)")
    p.add_argument(
        "--model",
        type=Path,
        default=None,
        help="behaviour library or model folder to time (default: test/data/model_reaching, 6-32-32-3 networks)",
    )
    p.add_argument("--only", default="", help="run only the configurations whose name contains this text")
    p.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="wall: perf_counter; cpu: process CPU time (robust on a machine shared with other jobs)",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="instead of timing, profile the update loop of each configuration (cProfile, functions by own time)",
    )
    return p.parse_args()


ARGS = _args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.blas_threads > 0:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(ARGS.blas_threads))

import numpy as np  # noqa: E402  (after the thread settings)

from dmp_recognition.dmp.library import BehaviourLibrary  # noqa: E402
from dmp_recognition.recognition.cumulative_reject import RejectCurve  # noqa: E402
from dmp_recognition.recognition.fusion import PrefixTemplates  # noqa: E402
from dmp_recognition.recognition.likelihood import ResidualNoiseModel  # noqa: E402
from dmp_recognition.recognition.modes import make_recognizer  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "test" / "data" / "model_reaching"


CLOCK = time.perf_counter


def per_update(rec, objects, frames=60) -> float:
    """Mean time (``CLOCK``) of one ``update`` over ``frames`` frames after 5 warm-up frames, microseconds
    (frames at the recognizer's rate)."""
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    dt = 1.0 / rec.rate_hz
    rec.start(0.0, x0, objects, v0)
    for k in range(1, 6):
        rec.update(k * dt, x0 + v0 * k * dt)
    t = CLOCK()
    for k in range(6, 6 + frames):
        rec.update(k * dt, x0 + v0 * k * dt)
    return (CLOCK() - t) / frames * 1e6


def main() -> None:
    global CLOCK
    args = ARGS or argparse.Namespace(
        blas_threads=1, repeats=5, horizons=[3, 5, 10], clock="wall", rates=[30.0], only="", profile=False, model=None
    )
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    lib = BehaviourLibrary.load(args.model or MODEL)
    rng = np.random.default_rng(0)
    small = {"LO": np.array([0.45, 0.17, 1.15]), "RO": np.array([0.45, -0.17, 1.15])}
    big = {f"o{k}": np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.1, 3) for k in range(334)}
    import torch

    print(
        f"BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS', 'library default')}, torch threads: "
        f"{torch.get_num_threads()}; median of {args.repeats} runs; {args.clock} clock; python "
        f"{sys.version.split()[0]}, numpy {np.__version__}, torch {torch.__version__}; load average "
        + " ".join(f"{v:.2f}" for v in os.getloadavg())
    )
    print(machine_figures(), flush=True)
    templates = synthetic_templates(lib, rng)
    curve = RejectCurve(values=np.full(60, 4.5), rate_hz=30.0, residual_mean_m=0.004, reject_threshold=2.0)
    for rate, H in ((r, h) for r in args.rates for h in args.horizons):
        var = np.full((3, H, 1), 0.01**2)
        nm = ResidualNoiseModel(
            behaviours=list(lib.behaviours_),
            var=var,
            counts=np.ones_like(var),
            dim=3,
            policy={"horizon": H, "rate_hz": rate},
        )
        configs = [
            ("paper", {}),
            ("reanchored", {"horizon": H}),
            ("reanchored tempo-shared", {"horizon": H, "tempos": (0.75, 1.0, 1.33), "tempo_pooling": "shared"}),
            (
                "reanchored tempo-shared midpoint",
                {"horizon": H, "tempos": (0.75, 1.0, 1.33), "tempo_pooling": "shared", "integrator": "midpoint"},
            ),
            ("reanchored midpoint", {"horizon": H, "integrator": "midpoint"}),
            ("calibrated", {"calibration": nm}),
            ("calibrated midpoint", {"calibration": nm, "integrator": "midpoint"}),
            ("reject euclidean", {"calibration": nm, "reject_threshold": 50.0, "score": "euclidean"}),
            ("tempo", {"calibration": nm}),
            ("fused", {"horizon": H, "templates": templates, "prefix_weight": 4.0}),
            ("fused_reject", {"horizon": H, "templates": templates, "prefix_weight": 4.0, "reject_curve": curve}),
        ]
        for name, kw in configs:
            if args.only not in name:
                continue
            mode = name.split()[0]
            if getattr(args, "profile", False):
                for objects, frames in ((small, 300), (big, 30)):
                    profile(make_recognizer(lib, mode, threshold=math.inf, rate_hz=rate, **kw), objects, frames, name)
                continue
            r6 = np.median(
                [
                    per_update(make_recognizer(lib, mode, threshold=math.inf, rate_hz=rate, **kw), small)
                    for _ in range(args.repeats)
                ]
            )
            r1k = np.median(
                [
                    per_update(make_recognizer(lib, mode, threshold=math.inf, rate_hz=rate, **kw), big, frames=10)
                    for _ in range(args.repeats)
                ]
            )
            print(
                f"{rate:5.0f} Hz H={H:2d} {name:32s} 6 hyp: {r6:8.0f} us/update   1002 hyp: {r1k / 1000:7.2f} "
                "ms/update",
                flush=True,
            )
        print()
    if not getattr(args, "profile", False):
        boundary_costs(lib, small, big, args.repeats)


def machine_figures() -> str:
    """What sets the per-frame cost on this machine, to compare figures taken on different CPUs: the CPU, the
    cost of one small numpy call (us; the few-hypothesis cost is made of them), float32 batched-product throughput
    at the shape of the forcing networks' hidden layer (GFLOP/s), and torch's tanh and logistic function per
    element (ns)."""
    import platform

    import torch

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass

    def best(f, n: int) -> float:
        f()
        runs = []
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(n):
                f()
            runs.append((time.perf_counter() - t) / n)
        return min(runs)

    a = np.zeros(3)
    call_us = best(lambda: np.add(a, a, out=a), 20000) * 1e6
    h = torch.rand(3, 3006, 32)
    w, out = torch.rand(3, 32, 32), torch.empty(3, 3006, 32)
    gflops = 2 * h.numel() * 32 / best(lambda: torch.bmm(h, w, out=out), 50) / 1e9
    tanh_ns = best(lambda: torch.tanh(h, out=out), 20) / h.numel() * 1e9
    sigm_ns = best(lambda: torch.sigmoid(h, out=out), 20) / h.numel() * 1e9
    return (
        f"machine: {model}, {os.cpu_count()} CPUs; numpy call {call_us:.2f} us, float32 products "
        f"{gflops:.1f} GFLOP/s, torch tanh {tanh_ns:.2f} ns and logistic {sigm_ns:.2f} ns per element"
    )


def profile(rec, objects, frames: int, name: str, top: int = 12) -> None:
    """Print the functions taking the most own time (s, and % of the loop) in ``frames`` updates."""
    import cProfile
    import pstats

    per_update(rec, objects, frames=5)
    prof = cProfile.Profile()
    prof.enable()
    per_update(rec, objects, frames=frames)
    prof.disable()
    stats = pstats.Stats(prof)
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])  # type: ignore[attr-defined]
    total = sum(v[2] for _, v in rows)
    print(f"{name}, {len(rec.labels)} hypotheses, {frames} frames: {total / frames * 1e6:.0f} us/update profiled")
    for (file, line, func), v in rows[:top]:
        where = f"{Path(file).name}:{line}({func})" if line else func
        print(f"  {v[2] / frames * 1e6:8.1f} us {100 * v[2] / total:5.1f} %  {where}")
    print(flush=True)


def synthetic_templates(lib, rng, per_behaviour: int = 60, frames: int = 60):
    """Prefix templates of the size the fused mode meets on the reaching sets: 60 demonstrations of 60 frames
    (2 s at 30 Hz) per behaviour, object-centred straight approaches with noise, m."""
    s = np.linspace(1.0, 0.0, frames)[:, None]
    motions = {
        b: [s * np.array([-0.35, 0.4, -0.2]) + rng.normal(0, 0.01, (frames, 3)) for _ in range(per_behaviour)]
        for b in lib.behaviours_
    }
    return PrefixTemplates(behaviours=list(lib.behaviours_), motions=motions, rate_hz=30.0)


def boundary_costs(lib, small, big, repeats) -> None:
    """Once-per-episode costs of the onset prior (added at start) and of the rest check (at the end, finish)."""
    from dmp_recognition.recognition.onset_prior import OnsetPrior
    from dmp_recognition.recognition.rest_check import RestCheck

    names = list(lib.behaviours_)
    prior = OnsetPrior(behaviours=names, mean=np.zeros((3, 3)), sigma=np.full(3, 0.03))
    rest = RestCheck(behaviours=names, rest=np.zeros((3, 3)), threshold=0.04)
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    for objects, label in ((small, "6 hyp"), (big, "1002 hyp")):
        row = {}
        for name, kw in (("start", {}), ("start + onset prior", {"onset_prior": prior})):
            rec = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf, **kw)
            ts = []
            for _ in range(repeats * 4):
                t = CLOCK()
                rec.start(0.0, x0, objects, v0)
                ts.append(CLOCK() - t)
                rec.stop()
            row[name] = np.median(ts) * 1e6
        rec = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf, rest_check=rest)
        ts = []
        for _ in range(repeats * 4):
            rec.start(0.0, x0, objects, v0)
            t = CLOCK()
            rec.finish(0.1, x0)
            ts.append(CLOCK() - t)
            rec.stop()
        row["finish + rest check"] = np.median(ts) * 1e6
        print(f"episode boundaries, {label}: " + ", ".join(f"{k} {v:.0f} us" for k, v in row.items()), flush=True)


if __name__ == "__main__":
    main()
