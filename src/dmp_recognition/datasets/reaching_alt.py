"""A second, independently designed reaching generator: other paths, other variability, every behaviour ending at
the object.

Purpose: claims about the recognizer should hold beyond the generator it was developed on
(:mod:`dmp_recognition.datasets.reaching`). This generator shares only the experiment's outline with that one (the
right wrist reaches one of two hanging objects in one of three ways, named ``R``, ``D``, ``L`` from the actor's
point of view, 3-D positions in metres at a motion-capture rate) and is designed from other assumptions. Its
parameters were set once from the modelling choices below and never adjusted to any recognizer's result.

Model of one trial
------------------
- **Path family: cubic Bezier curves.** ``p(u) = (1-u)^3 S + 3 (1-u)^2 u C1 + 3 (1-u) u^2 C2 + u^3 E``. The two
  control points sit at fractions ``a1`` and ``a2`` of the way from start to end, displaced sideways by the
  approach: ``R`` to the actor's right, ``L`` to the left, ``D`` not at all. The displacement direction is turned
  about the start-end axis by a random roll angle (the "sideways" plane is not the horizontal one), and its
  amplitude is drawn per trial from a mixture: with probability ``absent_curvature_prob`` the path shows no
  lateral approach at all (amplitude ~0), with ``weak_curvature_prob`` a weak one, otherwise a log-normal
  amplitude around ``lateral_median``.
- **End point: the object.** Every behaviour ends at the object centre (plus ``end_sd`` of noise): the approach
  side differs, the end does not (``end_offset`` can move them apart for a variant).
- **Speed: log-normal velocity profile** (the delta-lognormal model of rapid human movements, Plamondon 1995):
  the path parameter is ``u(t) = Phi((ln(t - t0) - mu) / s)``, an asymmetric bell with a long tail, with ``s``
  drawn per trial; movement times (the 2 %-98 % span of the profile) log-normal with a wide spread.
- **Start:** a rest location per block of trials (the actor shifts between blocks) plus per-trial scatter.
- **Objects:** fixed per block (re-hung between blocks), no swing within a trial.
- **Tremor:** an 8-12 Hz oscillation of random phase and 0.2-0.8 mm amplitude per axis, plus white marker
  noise; **occlusions:** a Poisson number of gaps per trial, each of 1-8 frames, placed uniformly.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.special import ndtr

from dmp_recognition.datasets.trials import Trial, TrialSet, paper_split

BEHAVIOURS = ("R", "D", "L")
SIDE = {"R": -1.0, "D": 0.0, "L": 1.0}  # lateral direction of the approach, +y = the actor's left


@dataclass
class AltReachingParameters:
    """Every parameter of the second reaching generator (metres, seconds, Hz).

    Attributes
    ----------
    rate_hz : float (default: 30)
        Motion-capture rate.
    repetitions : int (default: 50)
        Trials per (behaviour, object) class.
    train_fraction : float (default: 0.6)
        Share of each class for training.
    block_size : int (default: 25)
        Trials per block (the actor's rest location and the objects are redrawn per block).
    objects : dict (default: LO at (0.50, 0.20, 1.10), RO at (0.50, -0.20, 1.10))
        Nominal object centres, m.
    object_block_sd : float (default: 0.02)
        Standard deviation of an object's position per block, m.
    start : tuple (default: (0.05, -0.30, 0.90))
        Nominal rest location of the wrist, m.
    start_block_sd, start_sd : float (default: 0.03, 0.02)
        Standard deviation of the rest location per block and of the start per trial, m.
    end_offset : dict (default: every behaviour (0, 0, 0))
        End point relative to the object centre per behaviour, m.
    end_sd : float (default: 0.008)
        Standard deviation of the end point, m.
    control_fractions : tuple (default: ((0.2, 0.45), (0.55, 0.85)))
        Ranges of a1 and a2, where along the start-end line the two control points sit.
    lateral_median : float (default: 0.10)
        Median lateral displacement of the control points of R and L, m (log-normal).
    lateral_log_sd : float (default: 0.35)
        Standard deviation of its logarithm.
    straight_sd : float (default: 0.015)
        Lateral displacement of D's control points, m (either side).
    absent_curvature_prob, weak_curvature_prob : float (default: 0.1, 0.2)
        Probabilities of a trial with no lateral approach (amplitude x 0-0.1) and with a weak one (x 0.2-0.5).
    roll_sd : float (default: 0.35)
        Standard deviation of the roll of the displacement about the start-end axis, rad.
    second_control_share : tuple (default: (0.3, 1.0))
        Range of the second control point's displacement as a share of the first's (how long the bow lasts).
    duration_median : float (default: 1.0)
        Median movement time, s.
    duration_log_sd : float (default: 0.3)
        Standard deviation of its logarithm (wider tempo spread).
    lognormal_sigma : tuple (default: (0.2, 0.45))
        Range of the log-normal profile's s (larger = more asymmetric, longer deceleration).
    rest_before, rest_after : tuple (default: (0.3, 1.0), (0.3, 1.0))
        Ranges of the rests before and after the motion, s.
    tremor_amplitude : tuple (default: (0.0002, 0.0008))
        Range of the tremor amplitude per axis, m.
    tremor_hz : tuple (default: (8.0, 12.0))
        Range of the tremor frequency, Hz.
    marker_noise_sd : float (default: 0.0004)
        White marker noise per axis, m.
    gaps_per_trial : float (default: 0.5)
        Mean number of occlusion gaps per trial (Poisson).
    gap_max : int (default: 8)
        Longest gap, frames.
    """

    rate_hz: float = 30.0
    repetitions: int = 50
    train_fraction: float = 0.6
    block_size: int = 25
    objects: dict = field(default_factory=lambda: {"LO": (0.50, 0.20, 1.10), "RO": (0.50, -0.20, 1.10)})
    object_block_sd: float = 0.02
    start: tuple[float, float, float] = (0.05, -0.30, 0.90)
    start_block_sd: float = 0.03
    start_sd: float = 0.02
    end_offset: dict = field(default_factory=lambda: {b: (0.0, 0.0, 0.0) for b in BEHAVIOURS})
    end_sd: float = 0.008
    control_fractions: tuple[tuple[float, float], tuple[float, float]] = ((0.2, 0.45), (0.55, 0.85))
    lateral_median: float = 0.10
    lateral_log_sd: float = 0.35
    straight_sd: float = 0.015
    absent_curvature_prob: float = 0.1
    weak_curvature_prob: float = 0.2
    roll_sd: float = 0.35
    second_control_share: tuple[float, float] = (0.3, 1.0)
    duration_median: float = 1.0
    duration_log_sd: float = 0.3
    lognormal_sigma: tuple[float, float] = (0.2, 0.45)
    rest_before: tuple[float, float] = (0.3, 1.0)
    rest_after: tuple[float, float] = (0.3, 1.0)
    tremor_amplitude: tuple[float, float] = (0.0002, 0.0008)
    tremor_hz: tuple[float, float] = (8.0, 12.0)
    marker_noise_sd: float = 0.0004
    gaps_per_trial: float = 0.5
    gap_max: int = 8


def bezier(u: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Cubic Bezier curve through control ``points`` (4, D) at parameters ``u`` (T,); returns (T, D)."""
    u = np.asarray(u, dtype=float)[:, None]
    w = np.hstack([(1 - u) ** 3, 3 * (1 - u) ** 2 * u, 3 * (1 - u) * u**2, u**3])
    return w @ np.asarray(points, dtype=float)


def lognormal_progress(t: np.ndarray, duration: float, sigma: float) -> np.ndarray:
    """Path parameter in [0, 1) of a log-normal velocity profile whose 2 %-98 % span is ``duration`` (s) from
    ``t = 0``: ``Phi((ln(t - t0) - mu) / sigma)`` with t0 (< 0) and mu chosen for that span."""
    z = 2.054  # Phi(2.054) = 0.98
    # span between the 2 % and 98 % points: exp(mu) (e^{z s} - e^{-z s}) = duration
    scale = duration / (math.exp(z * sigma) - math.exp(-z * sigma))
    mu = math.log(scale)
    t0 = -scale * math.exp(-z * sigma)  # the 2 % point at t = 0
    tt = np.asarray(t, dtype=float) - t0
    out = np.zeros_like(tt)
    pos = tt > 0
    out[pos] = ndtr((np.log(tt[pos]) - mu) / sigma)  # starts smoothly at t0 (< 0), tends to 1
    return out


def _lateral_axis(start: np.ndarray, end: np.ndarray, roll: float) -> np.ndarray:
    """Unit vector perpendicular to start->end, the horizontal left (+y) direction rolled by ``roll`` (rad)."""
    axis = end - start
    axis = axis / max(np.linalg.norm(axis), 1e-9)
    left = np.array([0.0, 1.0, 0.0]) - axis * axis[1]
    left /= max(np.linalg.norm(left), 1e-9)
    up = np.cross(axis, left)
    return math.cos(roll) * left + math.sin(roll) * up


def _amplitude(behaviour: str, rng: np.random.Generator, p: AltReachingParameters) -> tuple[float, str]:
    """Signed lateral displacement (m, + = the actor's left) and the curvature kind of one trial."""
    if behaviour == "D":
        return float(rng.normal(0.0, p.straight_sd)), "straight"
    draw = rng.random()
    base = p.lateral_median * math.exp(rng.normal(0.0, p.lateral_log_sd))
    if draw < p.absent_curvature_prob:
        return SIDE[behaviour] * base * rng.uniform(0.0, 0.1), "absent"
    if draw < p.absent_curvature_prob + p.weak_curvature_prob:
        return SIDE[behaviour] * base * rng.uniform(0.2, 0.5), "weak"
    return SIDE[behaviour] * base, "normal"


def _occlude(hand: np.ndarray, rng: np.random.Generator, p: AltReachingParameters) -> int:
    n = hand.shape[0]
    dropped = 0
    for _ in range(int(rng.poisson(p.gaps_per_trial))):
        length = int(rng.integers(1, p.gap_max + 1))
        k = int(rng.integers(0, max(1, n - length)))
        hand[k : k + length] = np.nan
        dropped += length
    return dropped


def generate_trial(
    behaviour: str,
    obj: str,
    rng: np.random.Generator,
    p: AltReachingParameters,
    trial_id: str,
    objects: dict,
    rest: np.ndarray,
) -> Trial:
    """One trial of ``behaviour`` on ``obj`` with the block's ``objects`` and rest location ``rest`` (m)."""
    if behaviour not in BEHAVIOURS or obj not in objects:
        raise ValueError(f"unknown class ({behaviour!r}, {obj!r})")
    start = rest + rng.normal(0.0, p.start_sd, 3)
    end = objects[obj] + np.asarray(p.end_offset[behaviour]) + rng.normal(0.0, p.end_sd, 3)
    amp, kind = _amplitude(behaviour, rng, p)
    lateral = _lateral_axis(start, end, rng.normal(0.0, p.roll_sd))
    a1, a2 = rng.uniform(*p.control_fractions[0]), rng.uniform(*p.control_fractions[1])
    share = rng.uniform(*p.second_control_share)
    c1 = start + a1 * (end - start) + amp * lateral
    c2 = start + a2 * (end - start) + share * amp * lateral
    duration = p.duration_median * math.exp(rng.normal(0.0, p.duration_log_sd))
    sigma = rng.uniform(*p.lognormal_sigma)
    rest0, rest1 = rng.uniform(*p.rest_before), rng.uniform(*p.rest_after)
    n = int(math.ceil((rest0 + duration + rest1) * p.rate_hz)) + 1
    t = np.arange(n) / p.rate_hz
    u = lognormal_progress(t - rest0, duration, sigma)
    hand = bezier(u, np.array([start, c1, c2, end]))
    freq, amp_t = rng.uniform(*p.tremor_hz), rng.uniform(*p.tremor_amplitude, 3)
    hand += amp_t[None] * np.sin(2 * math.pi * freq * t[:, None] + rng.uniform(0, 2 * math.pi, 3)[None])
    hand += rng.normal(0.0, p.marker_noise_sd, hand.shape)
    dropped = _occlude(hand, rng, p)
    meta = {
        "duration": duration,
        "rest_before": rest0,
        "rest_after": rest1,
        "curvature": kind,
        "lateral_m": amp,
        "lognormal_sigma": sigma,
        "control_fractions": [a1, a2],
        "dropped_frames": dropped,
        "motion_start_time": rest0,
        "motion_end_time": rest0 + duration,
    }
    return Trial(
        t=t,
        hand=hand,
        objects={k: v.copy() for k, v in objects.items()},
        behaviour=behaviour,
        object=obj,
        trial_id=trial_id,
        meta=meta,
    )


def generate_reaching_alt(params: AltReachingParameters | None = None, seed: int = 2010) -> TrialSet:
    """The whole second reaching set: every class ``params.repetitions`` times in blocks, split 60/40 per class.

    Parameters
    ----------
    params : AltReachingParameters, optional
        Generator parameters (defaults documented in :class:`AltReachingParameters`).
    seed : int, optional (default: 2010)
        Seed of everything (blocks, trial draws and the split).

    Returns
    -------
    TrialSet
        Trials ordered by block, ids like ``"alt_R_LO_007"``, ``split`` set, parameters in ``generator``.
    """
    p = params or AltReachingParameters()
    rng = np.random.default_rng(seed)
    classes = [(b, o) for b in BEHAVIOURS for o in p.objects]
    order = [c for c in classes for _ in range(p.repetitions)]
    order = [order[i] for i in rng.permutation(len(order))]  # classes interleaved across blocks
    counts = dict.fromkeys(classes, 0)
    trials = []
    for k, (b, o) in enumerate(order):
        if k % p.block_size == 0:
            objects = {
                name: np.asarray(pos, float) + rng.normal(0.0, p.object_block_sd, 3) for name, pos in p.objects.items()
            }
            rest = np.asarray(p.start, float) + rng.normal(0.0, p.start_block_sd, 3)
        trials.append(generate_trial(b, o, rng, p, f"alt_{b}_{o}_{counts[(b, o)]:03d}", objects, rest))
        counts[(b, o)] += 1
    paper_split(trials, p.train_fraction, seed=seed)
    gen = {"name": "dmp_recognition.datasets.reaching_alt", "seed": seed, "parameters": asdict(p)}
    return TrialSet(
        trials=trials,
        objects=list(p.objects),
        behaviours=list(BEHAVIOURS),
        rate_hz=p.rate_hz,
        dim=3,
        description="Second generated reaching set (Bezier paths, log-normal speed, every behaviour "
        "ends at the object)",
        generator=gen,
    )


GENERATORS = {
    "reaching": "dmp_recognition.datasets.reaching:generate_reaching",
    "reaching_alt": "dmp_recognition.datasets.reaching_alt:generate_reaching_alt",
}


def generate(name: str, seed: int = 2010, **parameters) -> TrialSet:
    """The trial set of generator ``name`` (:data:`GENERATORS`) with ``parameters`` overriding its defaults."""
    import importlib

    if name not in GENERATORS:
        raise ValueError(f"unknown generator {name!r}; choose from {sorted(GENERATORS)}")
    module, func = GENERATORS[name].split(":")
    mod = importlib.import_module(module)
    params_cls = mod.ReachingParameters if name == "reaching" else AltReachingParameters
    return getattr(mod, func)(params_cls(**parameters), seed=seed)
