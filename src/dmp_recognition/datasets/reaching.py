"""Generator of the paper's experiment (section 4): the actor's right wrist reaching two hanging objects.

The paper's recordings are not public, so this module generates a stand-in with the realism listed below
(occlusions, marker noise, tremor, tempo and start spread, weak curvature). Every parameter, its unit and its
default is in :class:`ReachingParameters`; ``seed`` fixes the whole set. The parameters were set once from human
reaching literature (bell-shaped minimum-jerk speed profiles, Flash & Hogan 1985; movement times of ~1 s for
40-50 cm reaches; physiological tremor ~1 mm) and from the geometry of the paper's figure 3, and are not tuned
against the recognizer.

World frame (metres): origin on the floor below the actor, x forward (towards the robot), y to the
actor's left, z up. Two objects hang at mid-distance, LO on the actor's left (+y), RO on the right (-y).

Behaviours (from the actor's point of view):
- ``R``: reach the object from its right side: the path bows to the actor's right (-y) and ends at the
  object's right side. R(LO) therefore travels between the two objects.
- ``D``: reach the object directly: a nearly straight path ending in front of the object.
- ``L``: reach from the left: the path bows to +y and ends at the object's left side. L(RO) also travels
  between the objects, so R(LO) and L(RO) look alike early on (the paper's main confusion).

Path of one trial: ``p(u) = S + (E - S) u + c b(u)`` for u in [0, 1], where S is the start, E the end point,
``b(u) = 64 w(u)^3 (1 - w(u))^3`` a smooth bump (zero value, slope and curvature at both ends) with the warp
``w(u) = u^q`` moving its peak, and ``c`` the deviation that makes the path pass the via point beside the
object. Time: ``u = sigma(tau^r)`` with the minimum-jerk profile ``sigma(s) = 10 s^3 - 15 s^4 + 6 s^5`` and
``tau = t / duration``, so the speed is bell-shaped with a peak skewed by r. Some trials (probability
``weak_curvature_prob``) show little and late curvature: humans do not always show the curvature expected
of the action (paper section 5).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialSet, paper_split

BEHAVIOURS = ("R", "D", "L")
OBJECTS = ("LO", "RO")


@dataclass
class ReachingParameters:
    """Every parameter of the generated reaching experiment (metres, seconds).

    Attributes
    ----------
    rate_hz : float (default: 30)
        Motion-capture rate (the paper's VZ4000 setting).
    repetitions : int (default: 50)
        Trials per (behaviour, object) class; the paper has 50 (300 in all).
    train_fraction : float (default: 0.6)
        Share of each class for training (the paper's 60/40 split).
    objects : dict (default: LO at (0.45, 0.17, 1.15), RO at (0.45, -0.17, 1.15))
        Object centres, m.
    object_jitter : float (default: 0.005)
        Standard deviation of each object's position per trial (hanging objects swing), m.
    start : tuple (default: (0.10, -0.25, 0.95))
        Mean start position of the right wrist, m.
    start_sd : tuple (default: (0.03, 0.03, 0.02))
        Per-axis standard deviation of the start, m.
    end_offset : dict
        Where the wrist stops relative to the object centre per behaviour, m (R: its right side, D: in
        front of it, L: its left side).
    end_sd : float (default: 0.01)
        Standard deviation of the end point, m.
    via_offset : dict
        Via point relative to the object centre per behaviour, m: how far beside the object the path bows.
    via_gain_sd : float (default: 0.25)
        Relative standard deviation of the curvature amplitude.
    straight_sd : float (default: 0.02)
        Lateral deviation of D paths, m.
    weak_curvature_prob : float (default: 0.2)
        Probability that a trial shows weak and late curvature.
    weak_gain : tuple (default: (0.2, 0.5))
        Curvature gain range of those trials.
    peak_warp : tuple (default: (0.6, 0.9))
        Range of q (bump peak position warp) in normal trials: the bow peaks at u = 0.5^(1/q), 0.31-0.46 of
        the path, i.e. the curvature shows early (the paper's "initial curvature").
    late_peak_warp : tuple (default: (1.5, 2.2))
        Range of q in weak-curvature trials (curvature appears late).
    lift_mean, lift_sd : float (default: 0.03, 0.01)
        Extra upward arc of the path at mid-motion, m.
    duration_median : float (default: 1.2)
        Median movement time, s (log-normal).
    duration_log_sd : float (default: 0.15)
        Standard deviation of log movement time.
    skew : tuple (default: (0.85, 1.15))
        Range of r, the speed-peak skew (r < 1: early peak).
    rest_before, rest_after : tuple (default: (0.4, 0.8))
        Ranges of the rests before and after the motion, s (so that trimming matters).
    tremor_sd : float (default: 0.001)
        Amplitude of slow physiological tremor / postural sway (low-pass noise), m.
    tremor_time_constant : float (default: 0.15)
        Correlation time of that noise, s.
    marker_noise_sd : float (default: 0.0003)
        White marker noise per axis, m (sub-millimetre, as for the VZ4000).
    dropout_prob : float (default: 0.005)
        Per-frame probability that an occlusion burst starts.
    dropout_max : int (default: 4)
        Longest occlusion burst, frames.
    speed_scale : tuple or None (default: None)
        Stress switch: multiply each trial's speed by a factor drawn from this range (e.g. (0.7, 1.4)).
    noise_scale : float (default: 1)
        Stress switch: multiply the marker noise.
    """

    rate_hz: float = 30.0
    repetitions: int = 50
    train_fraction: float = 0.6
    objects: dict = field(default_factory=lambda: {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)})
    object_jitter: float = 0.005
    start: tuple = (0.10, -0.25, 0.95)
    start_sd: tuple = (0.03, 0.03, 0.02)
    end_offset: dict = field(
        default_factory=lambda: {"R": (-0.01, -0.07, 0.0), "D": (-0.07, 0.0, 0.0), "L": (-0.01, 0.07, 0.0)}
    )
    end_sd: float = 0.01
    via_offset: dict = field(
        default_factory=lambda: {"R": (-0.04, -0.15, 0.02), "D": (-0.12, 0.0, 0.0), "L": (-0.04, 0.15, 0.02)}
    )
    via_gain_sd: float = 0.25
    straight_sd: float = 0.02
    weak_curvature_prob: float = 0.2
    weak_gain: tuple = (0.2, 0.5)
    peak_warp: tuple = (0.6, 0.9)
    late_peak_warp: tuple = (1.5, 2.2)
    lift_mean: float = 0.03
    lift_sd: float = 0.01
    duration_median: float = 1.2
    duration_log_sd: float = 0.15
    skew: tuple = (0.85, 1.15)
    rest_before: tuple = (0.4, 0.8)
    rest_after: tuple = (0.4, 0.8)
    tremor_sd: float = 0.001
    tremor_time_constant: float = 0.15
    marker_noise_sd: float = 0.0003
    dropout_prob: float = 0.005
    dropout_max: int = 4
    speed_scale: tuple | None = None
    noise_scale: float = 1.0


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]."""
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def _bump(u: np.ndarray, q: float) -> np.ndarray:
    w = np.clip(u, 0.0, 1.0) ** q
    return 64.0 * w**3 * (1.0 - w) ** 3


def _low_pass_noise(rng: np.random.Generator, n: int, dim: int, sd: float, tau: float, dt: float) -> np.ndarray:
    a = np.exp(-dt / tau)
    e = rng.normal(0.0, sd * np.sqrt(1 - a * a), (n, dim))
    out = np.empty((n, dim))
    out[0] = rng.normal(0.0, sd, dim)
    for k in range(1, n):
        out[k] = a * out[k - 1] + e[k]
    return out


def generate_trial(behaviour: str, obj: str, rng: np.random.Generator, p: ReachingParameters, trial_id: str) -> Trial:
    """One trial of ``behaviour`` on ``obj`` drawn with ``rng`` (see the module docstring for the model)."""
    if behaviour not in BEHAVIOURS or obj not in p.objects:
        raise ValueError(f"unknown class ({behaviour!r}, {obj!r})")
    dt = 1.0 / p.rate_hz
    objects = {name: np.asarray(pos) + rng.normal(0, p.object_jitter, 3) for name, pos in p.objects.items()}
    goal = objects[obj]
    start = np.asarray(p.start) + rng.normal(0, 1, 3) * np.asarray(p.start_sd)
    end = goal + np.asarray(p.end_offset[behaviour]) + rng.normal(0, p.end_sd, 3)
    weak = bool(rng.random() < p.weak_curvature_prob)
    q = rng.uniform(*(p.late_peak_warp if weak else p.peak_warp))
    gain = rng.uniform(*p.weak_gain) if weak else max(0.0, 1.0 + rng.normal(0, p.via_gain_sd))
    via = goal + np.asarray(p.via_offset[behaviour])
    # deviation c such that p(u*) = via where the bump peaks (u* = 0.5^(1/q)); lateral and vertical only
    u_peak = 0.5 ** (1.0 / q)
    base = start + (end - start) * u_peak
    c = (via - base) * gain
    if behaviour == "D":
        c = np.array([0.0, rng.normal(0, p.straight_sd), 0.0])
    c[0] *= 0.5  # the bow is mostly sideways; keep depth progress monotone
    c[2] += rng.normal(p.lift_mean, p.lift_sd)
    duration = float(np.exp(np.log(p.duration_median) + rng.normal(0, p.duration_log_sd)))
    if p.speed_scale is not None:
        duration /= rng.uniform(*p.speed_scale)
    r = rng.uniform(*p.skew)
    rest0, rest1 = rng.uniform(*p.rest_before), rng.uniform(*p.rest_after)
    n = int(np.ceil((rest0 + duration + rest1) * p.rate_hz)) + 1
    t = np.arange(n) * dt
    tau = np.clip((t - rest0) / duration, 0.0, 1.0)
    u = minimum_jerk(tau**r)
    path = start[None] + (end - start)[None] * u[:, None] + c[None] * _bump(u, q)[:, None]
    hand = path + _low_pass_noise(rng, n, 3, p.tremor_sd, p.tremor_time_constant, dt)
    hand += rng.normal(0, p.marker_noise_sd * p.noise_scale, hand.shape)
    k = 0
    dropped = 0
    while k < n:
        if rng.random() < p.dropout_prob:
            length = int(rng.integers(1, p.dropout_max + 1))
            hand[k : k + length] = np.nan
            dropped += min(length, n - k)
            k += length
        k += 1
    meta = {
        "duration": duration,
        "rest_before": rest0,
        "rest_after": rest1,
        "weak_curvature": weak,
        "curvature_gain": float(gain),
        "peak_warp": float(q),
        "skew": float(r),
        "dropped_frames": dropped,
        "motion_start_time": rest0,
        "motion_end_time": rest0 + duration,
    }
    return Trial(t=t, hand=hand, objects=objects, behaviour=behaviour, object=obj, trial_id=trial_id, meta=meta)


def generate_reaching(params: ReachingParameters | None = None, seed: int = 2010) -> TrialSet:
    """The whole generated experiment: every class ``params.repetitions`` times, split 60/40 per class.

    Parameters
    ----------
    params : ReachingParameters, optional
        Generator parameters (defaults documented in :class:`ReachingParameters`).
    seed : int, optional (default: 2010)
        Seed of everything (trial draws and the train/test split).

    Returns
    -------
    TrialSet
        Trials ordered by class, ids like ``"R_LO_007"``, ``split`` set, generator parameters in
        ``generator``.
    """
    p = params or ReachingParameters()
    rng = np.random.default_rng(seed)
    trials = []
    for b in BEHAVIOURS:
        for o in p.objects:
            for k in range(p.repetitions):
                trials.append(generate_trial(b, o, rng, p, f"{b}_{o}_{k:03d}"))
    paper_split(trials, p.train_fraction, seed=seed)
    gen = {"name": "dmp_recognition.datasets.reaching", "seed": seed, "parameters": asdict(p)}
    return TrialSet(
        trials=trials,
        objects=list(p.objects),
        behaviours=list(BEHAVIOURS),
        rate_hz=p.rate_hz,
        dim=3,
        description="Generated stand-in for Akgun et al. 2010's reaching experiment",
        generator=gen,
    )
