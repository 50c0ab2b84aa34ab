"""Simple synthetic reaching trials for the simulator's tests and benchmarks (not the experiment's data set).

The experiment's generator is :func:`dmp_recognition.datasets.reaching.generate_reaching`; this module only
provides small, fast, fully controlled trials: a rest, a minimum-jerk straight reach from a start point to
beside an object, a rest, with optional white marker noise.
"""

from __future__ import annotations

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialSet

DEFAULT_OBJECTS = {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)}
DEFAULT_START = (0.10, -0.25, 0.95)
BEHAVIOUR_OFFSETS = {"R": (-0.01, -0.07, 0.0), "D": (-0.07, 0.0, 0.0), "L": (-0.01, 0.07, 0.0)}


def straight_reach(
    start, end, duration_s: float, rest_before_s: float, rest_after_s: float, rate_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, shape (T,)) and positions (m, shape (T, 3)) of a minimum-jerk reach between rests."""
    n = int(np.ceil((rest_before_s + duration_s + rest_after_s) * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    s = np.clip((t - rest_before_s) / duration_s, 0.0, 1.0)
    u = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    return t, start[None] + (end - start)[None] * u[:, None]


def synthetic_trials(
    n_per_class: int = 1,
    rate_hz: float = 30.0,
    seed: int = 0,
    noise_m: float = 0.0003,
    duration_s: float = 1.0,
    rest_s: float = 0.5,
    split: str | None = "test",
) -> TrialSet:
    """``n_per_class`` trials of each (behaviour, object) pair (R/D/L x LO/RO).

    Parameters
    ----------
    n_per_class : int, optional (default: 1)
    rate_hz : float, optional (default: 30)
    seed : int, optional (default: 0)
        Seed of the start jitter (1 cm) and the marker noise.
    noise_m : float, optional (default: 0.0003)
        White marker noise per axis, metres.
    duration_s, rest_s : float, optional (default: 1.0, 0.5)
        Movement time and rest before / after, seconds.
    split : str or None, optional (default: "test")
        Split assigned to every trial.
    """
    rng = np.random.default_rng(seed)
    trials = []
    for b, off in BEHAVIOUR_OFFSETS.items():
        for o, centre in DEFAULT_OBJECTS.items():
            for k in range(n_per_class):
                start = np.asarray(DEFAULT_START) + rng.normal(0, 0.01, 3)
                end = np.asarray(centre) + np.asarray(off)
                t, x = straight_reach(start, end, duration_s, rest_s, rest_s, rate_hz)
                x = x + rng.normal(0, noise_m, x.shape)
                trials.append(
                    Trial(
                        t=t,
                        hand=x,
                        objects={n: np.asarray(c) for n, c in DEFAULT_OBJECTS.items()},
                        behaviour=b,
                        object=o,
                        trial_id=f"{b}_{o}_{k:03d}",
                        split=split,
                        meta={"motion_start_time": rest_s, "motion_end_time": rest_s + duration_s},
                    )
                )
    return TrialSet(
        trials=trials,
        objects=list(DEFAULT_OBJECTS),
        behaviours=list(BEHAVIOUR_OFFSETS),
        rate_hz=rate_hz,
        dim=3,
        description="dmp_recognition.testing.synthetic straight reaches",
        generator={"name": "dmp_recognition.testing.synthetic", "seed": seed, "noise_m": noise_m},
    )
