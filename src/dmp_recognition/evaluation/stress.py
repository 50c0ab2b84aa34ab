"""Stress variants of a test set as transformations of the SAME trials; the same trials at another frame rate.

Every variant keeps the trial ids, labels, objects and split of the clean trials, so a variant's accuracy
differs from the clean accuracy only through the perturbation (no other random trials):

- :func:`time_warp` (speed x0.7-1.4): the motion between ``meta["motion_start_time"]`` and
  ``meta["motion_end_time"]`` (or the speed-trimmed motion when the trial has no such metadata) is replayed
  ``factor`` times faster (duration / factor); the rests before and after keep their length. The hand is
  resampled at the trial's frame rate by linear interpolation; a resampled frame is occluded (NaN) when an
  occluded original frame is one of its two interpolation neighbours.
- :func:`add_marker_noise` (marker noise x5): extra white noise per axis so that the total marker noise variance
  is ``scale**2`` times the generator's (extra SD = base SD x sqrt(scale**2 - 1); 0.3 mm x 4.9 for x5).
- :func:`add_dropout_bursts` (dropout bursts <= 10 frames): bursts of occluded frames as the generator draws them
  (a burst starts at a frame with probability ``prob``, length uniform in 1..``max_len``), on top of the trial's
  own occlusions.
- onset detected late is not a transformation of the data (``recognize_trial(..., onset_delay=3)``).

The random draws of a trial depend only on the seed and the trial id (:func:`trial_rng`), not on the order of
the trials. :func:`stress_draws` repeats the three random variants with independent seeds, so that a variant's
cost is estimated over several draws rather than one (a single draw of 120 trials moves by several points).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence

import numpy as np

from dmp_recognition import preprocessing as pp

SPEED_RANGE = (0.7, 1.4)  # speed factors (duration / factor)
MARKER_NOISE_SD = 0.0003  # m: the reaching generator's white marker noise per axis
NOISE_SCALE = 5.0  # SD multiplier of the total marker noise (variance x 25)
DROPOUT_PROB = 0.005  # per frame: the generator's burst start probability
DROPOUT_MAX = 10  # frames
ONSET_DELAY = 3  # frames
STRESS_SEED = 7


class StressError(ValueError):
    """A stress transformation got parameters or a trial it cannot use."""


def trial_rng(seed: int, trial_id: str) -> np.random.Generator:
    """Random generator of one trial: depends on ``seed`` and ``trial_id`` only."""
    return np.random.default_rng([int(seed), zlib.crc32(str(trial_id).encode("utf-8"))])


def motion_interval(trial) -> tuple[float, float]:
    """(start, end) of the trial's motion, s: from its metadata, else the speed-trimmed motion."""
    m = trial.meta or {}
    if "motion_start_time" in m and "motion_end_time" in m:
        a, b = float(m["motion_start_time"]), float(m["motion_end_time"])
    else:
        i, j = pp.trim_by_speed(trial.t, trial.hand)
        a, b = float(trial.t[i]), float(trial.t[j - 1])
    if not b > a:
        raise StressError(f"trial {trial.trial_id}: empty motion interval ({a}, {b})")
    return a, b


def _resample(t_src: np.ndarray, values: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (T, D) at ``t_query``; NaN where a neighbour is NaN."""
    idx = np.clip(np.searchsorted(t_src, t_query, side="right") - 1, 0, len(t_src) - 2)
    w = np.clip((t_query - t_src[idx]) / np.maximum(t_src[idx + 1] - t_src[idx], 1e-12), 0.0, 1.0)[:, None]
    return values[idx] * (1.0 - w) + values[idx + 1] * w  # NaN propagates from either neighbour


def resample_rate(trial, rate_hz: float):
    """The same trial sampled at ``rate_hz`` (Hz) by linear interpolation over its time span (occluded where a
    neighbouring source frame is); same id, labels, split; time-varying objects resampled too."""
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise StressError(f"rate must be finite and > 0 Hz, got {rate_hz}")
    t = trial.t
    if t.size < 2:
        raise StressError(f"trial {trial.trial_id}: needs at least two frames to resample")
    n = int(math.floor((t[-1] - t[0]) * rate + 1e-9)) + 1
    tn = t[0] + np.arange(n) / rate
    objects = {k: (_resample(t, v, tn) if np.ndim(v) == 2 else np.array(v)) for k, v in trial.objects.items()}
    return type(trial)(
        t=tn,
        hand=_resample(t, trial.hand, tn),
        objects=objects,
        behaviour=trial.behaviour,
        object=trial.object,
        trial_id=trial.trial_id,
        split=trial.split,
        meta=dict(trial.meta or {}, resampled_hz=rate),
    )


def time_warp(trial, factor: float):
    """The trial with its motion ``factor`` times faster (duration / factor), rests kept (see module doc).

    Parameters
    ----------
    trial : Trial
    factor : float
        Speed factor (> 0); 1.4 = 40 % faster, 0.7 = 30 % slower.

    Returns
    -------
    Trial
        Same id, labels, split and objects (time-varying objects resampled); times at the original frame rate
        from the original first time; ``meta`` gains ``speed_factor`` and the new ``duration`` and
        ``motion_end_time``.
    """
    factor = float(factor)
    if not (math.isfinite(factor) and factor > 0):
        raise StressError(f"speed factor must be finite and > 0, got {factor}")
    t = trial.t
    if t.size < 2:
        raise StressError(f"trial {trial.trial_id}: needs at least two frames to time-warp")
    dt = float(np.median(np.diff(t)))
    a, b = motion_interval(trial)
    d_new = (b - a) / factor
    t_end_new = float(t[-1]) - (b - a) + d_new
    n = int(math.floor((t_end_new - t[0]) / dt + 1e-9)) + 1
    tn = t[0] + np.arange(n) * dt
    src = np.where(tn < a, tn, np.where(tn <= a + d_new, a + (tn - a) * factor, tn + (b - a) - d_new))
    src = np.clip(src, t[0], t[-1])
    objects = {k: (_resample(t, v, src) if np.ndim(v) == 2 else np.array(v)) for k, v in trial.objects.items()}
    meta = dict(trial.meta or {}, speed_factor=factor, duration=d_new, motion_start_time=a, motion_end_time=a + d_new)
    return type(trial)(
        t=tn,
        hand=_resample(t, trial.hand, src),
        objects=objects,
        behaviour=trial.behaviour,
        object=trial.object,
        trial_id=trial.trial_id,
        split=trial.split,
        meta=meta,
    )


def add_marker_noise(trial, rng: np.random.Generator, scale: float = NOISE_SCALE, base_sd: float = MARKER_NOISE_SD):
    """The trial with extra white noise so the total marker noise SD is ``scale`` x ``base_sd`` (m)."""
    if not (scale >= 1 and base_sd >= 0):
        raise StressError(f"noise scale must be >= 1 and base SD >= 0, got {scale}, {base_sd}")
    extra = base_sd * math.sqrt(scale**2 - 1.0)
    hand = trial.hand + rng.normal(0.0, extra, trial.hand.shape)
    return type(trial)(
        t=trial.t.copy(),
        hand=hand,
        objects=trial.objects,
        behaviour=trial.behaviour,
        object=trial.object,
        trial_id=trial.trial_id,
        split=trial.split,
        meta=dict(trial.meta or {}, extra_noise_sd=extra),
    )


def add_dropout_bursts(trial, rng: np.random.Generator, max_len: int = DROPOUT_MAX, prob: float = DROPOUT_PROB):
    """The trial with extra bursts of occluded frames (NaN rows), at most ``max_len`` frames each."""
    if int(max_len) < 1 or not 0 <= prob <= 1:
        raise StressError(f"max_len must be >= 1 and prob in [0, 1], got {max_len}, {prob}")
    hand = trial.hand.copy()
    n = len(hand)
    bursts = []
    k = 0
    while k < n:
        if rng.random() < prob:
            length = int(rng.integers(1, int(max_len) + 1))
            hand[k : k + length] = np.nan
            bursts.append((k, min(length, n - k)))
            k += length
        k += 1
    return type(trial)(
        t=trial.t.copy(),
        hand=hand,
        objects=trial.objects,
        behaviour=trial.behaviour,
        object=trial.object,
        trial_id=trial.trial_id,
        split=trial.split,
        meta=dict(trial.meta or {}, stress_bursts=bursts),
    )


def stress_variants(trials: Sequence, seed: int = STRESS_SEED) -> dict:
    """The four stress variants of ``trials``: name -> (transformed trials, onset delay in frames)."""
    speed = [time_warp(tr, trial_rng(seed, tr.trial_id).uniform(*SPEED_RANGE)) for tr in trials]
    noise = [add_marker_noise(tr, trial_rng(seed + 1, tr.trial_id)) for tr in trials]
    drop = [add_dropout_bursts(tr, trial_rng(seed + 2, tr.trial_id)) for tr in trials]
    return {
        f"speed x{SPEED_RANGE[0]}-{SPEED_RANGE[1]}": (speed, 0),
        f"marker noise x{NOISE_SCALE:g}": (noise, 0),
        f"dropout bursts <= {DROPOUT_MAX} frames": (drop, 0),
        f"onset {ONSET_DELAY} frames late": (list(trials), ONSET_DELAY),
    }


DRAW_SEED_STEP = 10  # seed offset between draws (each draw uses seed, seed + 1, seed + 2 for its variants)


def stress_draws(trials: Sequence, seed: int = STRESS_SEED, draws: int = 5) -> dict:
    """``draws`` independent draws of the random stress variants (one of the deterministic late onset):
    name -> list of (transformed trials, onset delay in frames). Draw 0 is :func:`stress_variants` with ``seed``."""
    if int(draws) < 1:
        raise StressError(f"draws must be >= 1, got {draws}")
    out: dict = {}
    for k in range(int(draws)):
        for name, variant in stress_variants(trials, seed=seed + DRAW_SEED_STEP * k).items():
            if variant[1] and k:  # the late onset does not depend on the seed
                continue
            out.setdefault(name, []).append(variant)
    return out
