"""Write ``speed_reference.json``: score histories and decisions of the shipped deployed model on a few generated
trials, the reference that test/test_modes_speed_equivalence.py holds the optimised per-frame code to.

    python test/data/make_speed_reference.py            # (re)writes test/data/speed_reference.json

Regenerate it only when the recognizer's numbers are meant to change (a model or a method change), never to make
a speed change pass.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.paths import share_path
from dmp_recognition.recognition.cumulative_reject import RejectCurve
from dmp_recognition.recognition.deployment import Deployment
from dmp_recognition.recognition.fusion import PrefixTemplates
from dmp_recognition.recognition.modes import make_recognizer
from dmp_recognition.recognition.recognizer import recognize_trial

OUT = Path(__file__).resolve().parent / "speed_reference.json"
SEED = 7  # generated trials (test split of a small generated set, with occlusions)
TRIALS = 3
SIGNIFICANT = 10  # digits stored per score
MANY_OBJECTS = 30  # the synthetic episode with 90 hypotheses (the large-batch code paths)


def deployment() -> Deployment:
    """The shipped deployed model (models/reaching_deployed)."""
    return Deployment.load(share_path("models/reaching_deployed"))


def trials() -> list:
    """The generated trials the reference is computed on."""
    return generate_reaching(ReachingParameters(repetitions=2, dropout_max=6), seed=SEED).test[:TRIALS]


def configurations(dep: Deployment) -> dict:
    """name -> (library, mode, factory parameters): the deployed configuration, paper mode, and the fused modes
    on the deployed dynamics with templates fitted on generated training trials."""
    lib, mode, params = dep.configuration("deployed")
    plib, pmode, pparams = dep.configuration("paper")
    dyn = {k: v for k, v in params.items() if k in ("horizon", "integrator", "tempos", "tempo_pooling")}
    train = generate_reaching(ReachingParameters(repetitions=4), seed=SEED + 1).train
    templates = PrefixTemplates.fit(train, lib.behaviours_, rate_hz=30.0)
    curve = RejectCurve(values=np.full(60, 4.5), rate_hz=30.0, residual_mean_m=0.004, reject_threshold=2.0)
    fused = {**dyn, "templates": templates, "prefix_weight": 4.0, "threshold": 3.0}
    return {
        "deployed": (lib, mode, params),
        "paper": (plib, pmode, pparams),
        "fused": (lib, "fused", fused),
        "fused_reject": (lib, "fused_reject", {**fused, "reject_curve": curve}),
    }


def _round(a: np.ndarray) -> list:
    return [float(f"{v:.{SIGNIFICANT}g}") for v in np.asarray(a, dtype=float).ravel()]


def run_trials(lib, mode: str, params: dict, trial_list) -> list:
    """Per trial: score histories (F x H, flattened), decision (behaviour, object, frame) or None, rejected."""
    out = []
    for tr in trial_list:
        res = recognize_trial(make_recognizer(lib, mode, **params), tr)
        d = res.decision
        out.append(
            {
                "trial": tr.trial_id,
                "shape": list(res.errors.shape),
                "errors": _round(res.errors),
                "decision": None if d is None else [d.behaviour, d.object, int(d.frame)],
                "rejected": bool(res.rejected),
            }
        )
    return out


def many_objects_episode(lib, mode: str, params: dict, frames: int = 40) -> dict:
    """Scores of a straight synthetic motion among ``MANY_OBJECTS`` random objects, every 5th frame."""
    rng = np.random.default_rng(SEED)
    objects = {f"o{k}": np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.1, 3) for k in range(MANY_OBJECTS)}
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    rec = make_recognizer(lib, mode, **{**params, "threshold": math.inf})
    rec.start(0.0, x0, objects, v0)
    rows = []
    for k in range(1, frames + 1):
        state = rec.update(k / 30.0, x0 + v0 * k / 30.0 + 0.02 * np.sin(k / 5.0))
        if k % 5 == 0:
            rows.append(_round(state.errors))
    return {"every": 5, "frames": frames, "errors": rows}


def main() -> None:
    dep = deployment()
    tl = trials()
    ref: dict = {"seed": SEED, "trials": [t.trial_id for t in tl], "configurations": {}}
    for name, (lib, mode, params) in configurations(dep).items():
        entry = {"mode": mode, "trials": run_trials(lib, mode, params, tl)}
        if name in ("deployed", "fused"):
            entry["many_objects"] = many_objects_episode(lib, mode, params)
        ref["configurations"][name] = entry
    OUT.write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)", file=sys.stderr)


if __name__ == "__main__":
    main()
