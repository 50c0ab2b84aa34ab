"""Per-frame update cost of the recognizer modes (6 hypotheses: the reaching library; 1,000: the same
library on 334 objects). Prints microseconds per update.

    python bench/bench_modes_update.py
"""

import math
import time
from pathlib import Path

import numpy as np

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.recognition.likelihood import ResidualNoiseModel
from dmp_recognition.recognition.modes import make_recognizer

MODEL = Path(__file__).resolve().parents[1] / "test" / "data" / "model_reaching"


def per_update(rec, objects, frames=60) -> float:
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    rec.start(0.0, x0, objects, v0)
    for k in range(1, 6):
        rec.update(k / 30, x0 + v0 * k / 30)
    t = time.perf_counter()
    for k in range(6, 6 + frames):
        rec.update(k / 30, x0 + v0 * k / 30)
    return (time.perf_counter() - t) / frames * 1e6


def main() -> None:
    lib = BehaviourLibrary.load(MODEL)
    rng = np.random.default_rng(0)
    small = {"LO": np.array([0.45, 0.17, 1.15]), "RO": np.array([0.45, -0.17, 1.15])}
    big = {f"o{k}": np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.1, 3) for k in range(334)}
    for H in (3, 5, 10):
        var = np.full((3, H, 1), 0.01 ** 2)
        nm = ResidualNoiseModel(behaviours=list(lib.behaviours_), var=var, counts=np.ones_like(var), dim=3,
                                policy={"horizon": H})
        configs = [("paper", {}), ("reanchored", {"horizon": H}), ("calibrated", {"calibration": nm}),
                   ("calibrated midpoint", {"calibration": nm, "integrator": "midpoint"}),
                   ("tempo", {"calibration": nm})]
        for name, kw in configs:
            mode = name.split()[0]
            r6 = per_update(make_recognizer(lib, mode, threshold=math.inf, **kw), small)
            r1k = per_update(make_recognizer(lib, mode, threshold=math.inf, **kw), big, frames=10)
            print(f"H={H:2d} {name:22s} 6 hyp: {r6:8.0f} us/update   1002 hyp: {r1k / 1000:7.2f} ms/update")
        print()


if __name__ == "__main__":
    main()
