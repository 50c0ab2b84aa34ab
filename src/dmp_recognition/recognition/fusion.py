"""Late fusion of the generative evidence with a nearest-demonstration prefix score (mode ``fused``).

The re-anchored modes score how well each behaviour's DMP predicts the next frames from every observed state:
local evidence, strong early in the motion, weak at separating two behaviours whose paths differ mostly in their
overall shape. The prefix baselines (``dmp_recognition.baselines``) score the whole observed prefix against the
training motions: global evidence, late. This mode adds both per hypothesis (b, o)::

    score_{b,o}(t) = generative score_{b,o}(t) + prefix_weight * P_{b,o}(t)

    P_{b,o}(t) = min over demonstrations n of b and tempos s of
                 sum_{frames k <= t} |(x_k - g_o) - m_n(s * (t_k - t_0))|^2          (m^2)

``m_n`` is demonstration n of behaviour b relative to its own object (object-centred like the DMPs, so one
demonstration serves every object), onset-aligned, interpolated linearly between its frames, held at its last
position after its end; ``s`` runs over a small tempo grid (the observed motion may be faster or slower than a
demonstration); frames are counted at the templates' rate (each frame's cost is scaled by template rate / stream
rate) so the score does not depend on the stream's rate. ``P`` is, up to 1/(2 sigma^2), the negative log-likelihood
of the prefix under the nearest demonstration with isotropic Gaussian marker noise: ``prefix_weight`` (1/m) plays
1/(2 sigma^2) relative to the generative score's unit, and is chosen with the threshold on validation demonstrations
only (:func:`choose_prefix_weight`), never on test data. With ``prefix_weight`` 0 the mode is its generative mode.

The demonstrations are stored as :class:`PrefixTemplates` (JSON, checked on load; no pickle). For validation
the templates must come from the gradient-training demonstrations only (a held-out trial would find itself).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.extended import ExtendedRecognizer
from dmp_recognition.recognition.model_files import read_json, write_json
from dmp_recognition.recognition.onset_prior import check_library_behaviours
from dmp_recognition.recognition.recognizer import RecognizerInputError

TEMPLATES_FORMAT = "dmp_recognition.prefix_templates"
TEMPLATES_VERSION = 1
DEFAULT_PREFIX_TEMPOS = (0.75, 1.0, 1.33)  # time-scales of the observed motion against a demonstration
SMALL_HYPOTHESES = 64  # up to this many hypotheses the prefix sums are updated in one gather
MIN_SCALE_M = 1e-6  # m: noise scales below this (1 um, far below any tracker's noise) are no evidence
PREFIX_WEIGHTS = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)  # 1/m, tried on validation


def snap_frames(frames):
    """Frame counts (float or array, possibly fractional) with those within 1e-6 of a whole number made whole: time
    since onset x a rate lands on whole frames only up to rounding, and timestamps that differ in their last digits
    must give the same frame."""
    f = np.asarray(frames, dtype=float)
    whole = np.rint(f)
    return np.where(np.abs(f - whole) < 1e-6, whole, f)


class PrefixTemplatesError(ValueError):
    """Prefix templates are missing, malformed, or do not match the library or stream they are used with."""


def object_centred_motion(trial, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> np.ndarray:
    """The trimmed, onset-aligned motion of a labelled trial relative to its object at onset, occluded frames held
    at the last observed position: array (F, D), m (the frames the recognizer sees)."""
    from dmp_recognition.baselines.prefix import motion_of_trial
    from dmp_recognition.recognition.recognizer import episode_bounds

    onset, _ = episode_bounds(trial, speed_threshold)
    _, x, _ = motion_of_trial(trial, speed_threshold)
    if trial.object not in trial.objects:
        raise PrefixTemplatesError(f"trial {trial.trial_id}: its object {trial.object!r} has no position")
    return x - trial.object_position(trial.object, onset)[None, :]


@dataclass
class PrefixTemplates:
    """Object-centred demonstrations per behaviour, the prefix score's templates.

    Attributes
    ----------
    behaviours : list of str
    motions : dict
        Behaviour -> list of arrays (F_n, D), m, relative to the demonstration's object at onset.
    rate_hz : float
        Frame rate of the demonstrations, Hz.
    speed_threshold : float
        Trimming threshold they were cut with, m/s.
    """

    behaviours: list
    motions: dict
    rate_hz: float = 30.0
    speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD
    report: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """Spatial dimension D."""
        return int(next(iter(self.motions.values()))[0].shape[1])

    @classmethod
    def fit(
        cls,
        trials: Sequence,
        behaviours: Sequence[str] | None = None,
        rate_hz: float = 30.0,
        speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD,
    ) -> PrefixTemplates:
        """Templates from labelled demonstrations (``rate_hz`` their frame rate, Hz; trimmed at
        ``speed_threshold``, m/s)."""
        names = list(behaviours) if behaviours is not None else sorted({t.behaviour for t in trials})
        motions: dict = {b: [] for b in names}
        for tr in trials:
            if tr.behaviour in motions:
                motions[tr.behaviour].append(object_centred_motion(tr, speed_threshold))
        empty = [b for b in names if not motions[b]]
        if empty:
            raise PrefixTemplatesError(f"no demonstration of behaviour(s) {empty}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise PrefixTemplatesError(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
        return cls(
            behaviours=names,
            motions=motions,
            rate_hz=float(rate_hz),
            speed_threshold=float(speed_threshold),
            report={"fitted_on": f"{sum(len(v) for v in motions.values())} demonstrations"},
        )

    def check_library(self, library) -> None:
        """Raise :class:`PrefixTemplatesError` unless the templates cover the library's behaviours."""
        check_library_behaviours(self.behaviours, self.dim, library, "prefix templates", PrefixTemplatesError)

    def stacked(self, behaviours: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(templates (B, N, L, D) padded with each motion's last position, valid (B, N)) for ``behaviours``."""
        L = max(len(m) for b in behaviours for m in self.motions[b])
        N = max(len(self.motions[b]) for b in behaviours)
        out = np.zeros((len(behaviours), N, L, self.dim))
        valid = np.zeros((len(behaviours), N), dtype=bool)
        for i, b in enumerate(behaviours):
            for n, m in enumerate(self.motions[b]):
                out[i, n, : len(m)] = m
                out[i, n, len(m) :] = m[-1]
                valid[i, n] = True
        return out, valid

    def to_dict(self) -> dict:
        """JSON-serialisable form (positions rounded to 0.01 mm)."""
        return {
            "format": TEMPLATES_FORMAT,
            "version": TEMPLATES_VERSION,
            "behaviours": list(self.behaviours),
            "rate_hz": self.rate_hz,
            "speed_threshold_m_s": self.speed_threshold,
            "units": "m",
            "motions_m": {b: [np.round(m, 5).tolist() for m in self.motions[b]] for b in self.behaviours},
            "report": self.report,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the templates as JSON to ``path``; returns the path."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> PrefixTemplates:
        """Read templates written by :meth:`save`; raises :class:`PrefixTemplatesError` naming the problem."""
        d = read_json(path, TEMPLATES_FORMAT, TEMPLATES_VERSION, PrefixTemplatesError, "prefix templates")
        try:
            behaviours = [str(b) for b in d["behaviours"]]
            motions = {b: [np.asarray(m, dtype=float) for m in d["motions_m"][b]] for b in behaviours}
            rate, speed = float(d["rate_hz"]), float(d["speed_threshold_m_s"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PrefixTemplatesError(f"{path}: missing or invalid field ({exc})") from None
        if d.get("units", "m") != "m":
            raise PrefixTemplatesError(f"{path}: units must be 'm', got {d.get('units')!r}")
        dims = {m.shape[1] if m.ndim == 2 else -1 for v in motions.values() for m in v}
        if (
            len(dims) != 1
            or -1 in dims
            or any(not v for v in motions.values())
            or not all(np.all(np.isfinite(m)) and len(m) for v in motions.values() for m in v)
        ):
            raise PrefixTemplatesError(f"{path}: motions_m must hold finite (frames, dim) arrays for every behaviour")
        if not (math.isfinite(rate) and rate > 0 and math.isfinite(speed) and speed > 0):
            raise PrefixTemplatesError(f"{path}: rate_hz and speed_threshold_m_s must be positive")
        return cls(
            behaviours=behaviours,
            motions=motions,
            rate_hz=rate,
            speed_threshold=speed,
            report=dict(d.get("report", {})),
        )


def as_templates(value) -> PrefixTemplates:
    """:class:`PrefixTemplates` from an instance or the path of its JSON file."""
    if isinstance(value, PrefixTemplates):
        return value
    if isinstance(value, (str, os.PathLike)):
        return PrefixTemplates.load(value)
    raise PrefixTemplatesError(
        f"mode 'fused' needs `templates`: PrefixTemplates or the path of their JSON file, got {type(value).__name__}"
    )


class FusedRecognizer(ExtendedRecognizer):
    """:class:`ExtendedRecognizer` whose hypothesis scores add ``prefix_weight`` x the nearest-demonstration prefix
    score (see the module docstring).

    Parameters
    ----------
    library : BehaviourLibrary
    templates : PrefixTemplates or path
        Object-centred demonstrations covering the library's behaviours.
    prefix_weight : float, optional (default: 0 = the generative scores alone)
        Weight of the prefix score, 1/m (>= 0).
    prefix_tempos : sequence of float, optional (default: (0.75, 1.0, 1.33))
        Time-scales of the observed motion against a demonstration.
    **kwargs
        Those of :class:`ExtendedRecognizer` (``rate_hz`` in Hz is the stream's rate).
    """

    PADDING_COST = 1e300  # m^2: prefix cost of the templates that pad a behaviour's list (never the nearest)

    def __init__(
        self, library, templates, prefix_weight: float = 0.0, prefix_tempos=DEFAULT_PREFIX_TEMPOS, **kwargs
    ) -> None:
        super().__init__(library, **kwargs)
        self.templates = as_templates(templates)
        self.templates.check_library(library)
        w = float(prefix_weight)
        if not (math.isfinite(w) and w >= 0):
            raise RecognizerInputError(f"prefix_weight must be a finite number >= 0 (1/m), got {prefix_weight!r}")
        tempos = np.atleast_1d(np.asarray(prefix_tempos, dtype=float))
        if tempos.ndim != 1 or not tempos.size or not np.all(np.isfinite(tempos) & (tempos > 0)):
            raise RecognizerInputError(f"prefix_tempos must be positive time-scales, got {prefix_tempos!r}")
        self.prefix_weight, self.prefix_tempos = w, tempos
        tpl, self._valid = self.templates.stacked(library.behaviours_)  # (B, N, L, D), (B, N)
        self._frame_scale = self.templates.rate_hz / float(self.rate_hz)  # template frames per stream frame
        self._tpl = np.ascontiguousarray(np.swapaxes(tpl, 1, 2))  # (B, L, N, D): one gather per frame
        self._tpl_c = np.ascontiguousarray(np.transpose(tpl, (0, 3, 2, 1)))  # (B, D, L, N), component-major
        # frame-to-frame steps of the templates (0 after the last frame): m(f) = m[k] + (f - k) step[k], k = floor f
        self._tpl_step = np.zeros_like(self._tpl)
        self._tpl_step[:, :-1] = np.diff(self._tpl, axis=1)
        self._tpl_step_c = np.ascontiguousarray(np.transpose(self._tpl_step, (0, 3, 1, 2)))  # (B, D, L, N)

    def start(self, t0, hand_position, objects, hand_velocity):
        self._prefix = None
        super().start(t0, hand_position, objects, hand_velocity)
        self._start_prefix()
        self._add_prefix(float(t0), np.asarray(hand_position, dtype=float))
        self._errors = self._pool()
        return self._state(float(t0))

    def _start_prefix(self) -> None:
        """Empty prefix sums for the episode's objects (``self.goals``, m).

        A few hypotheses: the sums P (B, n, S * N) themselves, column s * N + template. Many: per behaviour and
        (tempo, template), with u_k = x_k - g0 - m(s t_k) (g0 the objects' mean) and c the frame scale, the sums
        W = [sum c u_k; sum c |u_k|^2] (B, D + 1, S * N) and C = sum c, so that with g' = g_o - g0
        P = sum c |u_k - g'|^2 = [-2 g', 1] . W + C |g'|^2: a frame costs O(S N), not O(n S N), and the scores
        are one product per behaviour (:meth:`prefix_scores`). Templates that pad a behaviour's list never win.
        """
        n = len(self.object_names)
        B, L, N, D = self._tpl.shape
        S = self.prefix_tempos.size
        self._tempo_frames = self.prefix_tempos * float(self.templates.rate_hz)  # template frames per second
        invalid = np.broadcast_to(~self._valid[:, None, :], (B, S, N)).reshape(B, 1, S * N)
        self._many = B * n > SMALL_HYPOTHESES
        if not self._many:
            self._goal4 = np.broadcast_to(self.goals[None, :, None, :], (B, n, 1, D)).copy()  # (B, n, 1, D)
            self._prefix = np.where(np.broadcast_to(invalid, (B, n, S * N)), np.inf, 0.0)
            return
        self._g0 = self.goals.mean(axis=0)
        gp = self.goals - self._g0
        self._gsq = np.tile((gp * gp).sum(axis=1), B)  # |g'|^2 per hypothesis
        self._G = torch.from_numpy(np.concatenate([-2.0 * gp, np.ones((n, 1))], axis=1))  # (n, D + 1)
        self._prefix = np.zeros((B, D + 1, S * N))
        self._prefix[:, D:] = np.where(invalid, self.PADDING_COST, 0.0)
        self._W = torch.from_numpy(self._prefix)
        self._C = 0.0
        self._score_buf = torch.empty((n, S * N), dtype=torch.float64)

    def _add_prefix(self, t: float, x: np.ndarray) -> None:
        """Add one observed frame (time s, position m) to every hypothesis' prefix sums."""
        B, L, N, D = self._tpl.shape
        k, w = self._template_time(t)
        c = self._frame_scale
        if not self._many:  # direct differences (exact, >= 0)
            m = self._tpl[:, k]  # (B, S, N, D)
            m += w[:, None, None] * self._tpl_step[:, k]
            d = m.reshape(B, 1, -1, D) - (x - self._goal4)  # (B, n, S * N, D)
            self._prefix += c * np.einsum("bhnd,bhnd->bhn", d, d)
            return
        m = self._tpl_c[:, :, k]  # (B, D, S, N)
        m += w[:, None] * self._tpl_step_c[:, :, k]
        u = (x - self._g0)[None, :, None] - m.reshape(B, D, -1)  # (B, D, S * N)
        W = self._prefix
        W[:, :D] += c * u
        W[:, D] += c * np.einsum("bdj,bdj->bj", u, u)
        self._C += c

    def _template_time(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Where each prefix tempo s puts the frame at time ``t`` (s) in the templates: the template frame
        f = s (t - t0) x template rate, as the frame k = floor(f) (at most the last) and the fraction w = f - k of
        the step to the next frame (the templates are interpolated linearly, so the score is continuous in time:
        timestamps that differ in their last digits give the same score). A time within 1e-6 frames of a template
        frame is that frame, so a demonstration still matches itself exactly."""
        L = self._tpl.shape[1]
        f = snap_frames(self._tempo_frames * (t - self.t0))
        k = np.minimum(np.floor(f), L - 1)
        return k.astype(np.intp), f - k

    def prefix_scores(self) -> np.ndarray:
        """Nearest-demonstration prefix score of every hypothesis, m^2 (shape (H,))."""
        if not self._many:
            return self._prefix.min(axis=2).reshape(-1)
        n = self._G.shape[0]
        out = np.empty(self._W.shape[0] * n)
        buf = self._score_buf
        for b in range(self._W.shape[0]):  # one behaviour at a time: the (n, S N) products stay in the cache
            torch.mm(self._G, self._W[b], out=buf)
            torch.amin(buf, dim=1, out=torch.from_numpy(out[b * n : (b + 1) * n]))
        out += self._C * self._gsq
        return np.maximum(out, 0.0)

    def update(self, t, hand_position):
        """Add one observed frame (time s, hand position m; NaN = occluded, skipped) and return the new state."""
        x = np.asarray(hand_position, dtype=float)
        if (
            self._active
            and x.shape == (self.library.dim_,)
            and np.all(np.isfinite(x))
            and math.isfinite(float(t))
            and float(t) > self._t_last
        ):
            self._add_prefix(float(t), x)
        return super().update(t, hand_position)

    def _pool(self) -> np.ndarray:
        base = super()._pool()
        if getattr(self, "_prefix", None) is None or self.prefix_weight == 0:
            return base
        return base + self.prefix_weight * self.prefix_scores()


def prefix_components(records_w0, records_w1):
    """Per-frame prefix scores (m^2) of the same trials from records of the fused mode at ``prefix_weight`` 0 and
    1: the mode is linear in the weight, so ``errors(w) = errors(0) + w * (errors(1) - errors(0))``."""
    return [r1.errors - r0.errors for r0, r1 in zip(records_w0, records_w1)]


def with_prefix_weight(records_w0, components, weight: float):
    """Copies of the fused mode's records at ``prefix_weight`` 0 with the scores it gives at ``weight`` (1/m)."""
    import copy

    out = []
    for r, c in zip(records_w0, components):
        r2 = copy.copy(r)
        r2.errors = r.errors + float(weight) * c
        out.append(r2)
    return out


def choose_prefix_weight(val_w0, val_w1, weights: Sequence[float] = PREFIX_WEIGHTS) -> tuple[float, list]:
    """The prefix weight (1/m) with the highest validation HM (its threshold chosen on the same validation
    records) and the table of (weight, validation HM, threshold, forced accuracy at 100 %)."""
    from dmp_recognition.evaluation import comparison as cmp
    from dmp_recognition.evaluation.metrics import forced_accuracy

    comps = prefix_components(val_w0, val_w1)
    rows = []
    for w in weights:
        rv = with_prefix_weight(val_w0, comps, w)
        op = cmp.choose_threshold(rv)
        forced = forced_accuracy(rv)
        rows.append(
            {
                "weight": float(w),
                "validation_hm": float(op["hm"]),
                "threshold": float(op["threshold"]),
                "validation_forced_100": float(_forced_at(forced, 1.0)),
            }
        )
    best = max(rows, key=lambda r: (r["validation_hm"], r["validation_forced_100"]))
    return best["weight"], rows


def likelihood_weight(val_w0, val_w1, leads_per_frame: int, dim: int) -> dict:
    """The prefix weight (1/m) that puts both scores on one log-likelihood scale, estimated on validation records
    of the fused mode at weights 0 and 1 (no search, so nothing is selected on a few dozen trials).

    The generative score adds ``leads_per_frame`` Euclidean prediction errors per frame (m): under a Laplace-like
    residual of mean ``b`` its negative log-likelihood is score / b. The prefix score adds ``dim`` squared
    per-axis distances per frame (m^2): under a Gaussian of per-axis variance ``s2`` its negative log-likelihood
    is P / (2 s2). Dividing the sum by 1/b gives ``weight = b / (2 s2)``. ``b`` and ``s2`` are the mean per-frame
    increments of the true hypothesis over the validation trials."""
    comps = prefix_components(val_w0, val_w1)
    gen, pre = [], []
    for r, c in zip(val_w0, comps):
        h = r.labels.index(tuple(r.true_label))
        gen.append(r.errors[-1, h] / r.motion_frames)
        pre.append(c[-1, h] / r.motion_frames)
    b = float(np.mean(gen)) / int(leads_per_frame)
    s2 = float(np.mean(pre)) / int(dim)
    if not (b > MIN_SCALE_M and s2 > MIN_SCALE_M**2):  # below 1 um: the validation trials are in the templates
        raise PrefixTemplatesError("likelihood_weight: the validation records carry no generative or prefix score")
    return {"weight": b / (2.0 * s2), "residual_mean_m": b, "prefix_variance_m2": s2, "trials": len(gen)}


def _forced_at(forced: dict, fraction: float) -> float:
    """Accuracy at ``fraction`` of the motion from :func:`~dmp_recognition.evaluation.metrics.forced_accuracy`."""
    return float(forced[min(forced, key=lambda k: abs(float(k) - fraction))])


def fused_arguments(p: dict, timing, frames, rollout_horizon, mode: str = "fused") -> dict:
    """Keyword arguments of :class:`FusedRecognizer` (and of its reject variant) from the factory's parameters
    ``p``: the re-anchored generative scores (Euclidean) plus the prefix score; ``timing`` converts frames between
    the model's rate and the stream's (see the factory)."""
    from dmp_recognition.recognition.error_models import EuclideanError
    from dmp_recognition.recognition.reanchored import ReanchoredRollout

    if p["templates"] is None:
        raise PrefixTemplatesError(f"mode {mode!r} needs `templates`: PrefixTemplates or the path of their JSON file")
    if frames is None and rollout_horizon is None:
        frames = p["horizon"]
    H, H_model = timing.horizon(frames, rollout_horizon)
    policy = ReanchoredRollout(
        horizon=H, leads=p["leads"], dt=1.0 / timing.rate, integrator=p["integrator"], tempos=p["tempos"]
    )
    return {
        "templates": p["templates"],
        "prefix_weight": p["prefix_weight"],
        "prefix_tempos": p["prefix_tempos"],
        "threshold": float(p["threshold"]),
        "rollout_policy": policy,
        "error_model": EuclideanError(),
        "score_scale": timing.score_scale(p["leads"], H, H_model),
        "rate_hz": timing.rate,
        "onset_prior": p["onset_prior"],
        "onset_prior_weight": float(p["onset_prior_weight"]),
        "rest_check": p["rest_check"],
        "tempo_pooling": p["tempo_pooling"],
        "velocity_window": timing.velocity_window(),
    }


def build_fused(library, p: dict, timing, frames, rollout_horizon) -> FusedRecognizer:
    """The factory's builder of mode ``fused`` (:func:`fused_arguments`)."""
    kwargs = fused_arguments(p, timing, frames, rollout_horizon)
    try:
        return FusedRecognizer(library, **kwargs)
    except RecognizerInputError as exc:
        from dmp_recognition.recognition.modes import ModeError

        raise ModeError(f"mode 'fused': {exc}") from None


def fused_leads_per_frame(dynamics: dict) -> int:
    """Euclidean prediction errors the generative score adds per frame with the re-anchored ``dynamics``
    (``horizon`` when every lead is scored, else 1)."""
    return int(dynamics.get("horizon", 3)) if dynamics.get("leads", "all") == "all" else 1


def fused_validation(
    library, fit_trials: Sequence, trial_sets: Sequence, rate_hz: float, dynamics: dict, speed_threshold: float
) -> dict:
    """Mode ``fused`` scored on validation trials against templates of the gradient-training demonstrations only.

    ``fit_trials`` give the templates (never a validation trial: it would find itself); ``trial_sets`` are
    ``(trials, onset delay in frames)`` pairs, the first the clean validation trials, on which
    :func:`likelihood_weight` measures the prefix weight (1/m). ``dynamics`` are the re-anchored factory
    parameters (``rate_hz`` in Hz, ``speed_threshold`` in m/s). Returns ``{"templates", "weight" (the
    :func:`likelihood_weight` dict), "records"}``: the records of every set at that weight (threshold inf).
    """
    from dmp_recognition.evaluation import comparison as cmp
    from dmp_recognition.recognition.factory import make_recognizer

    templates = PrefixTemplates.fit(fit_trials, library.behaviours_, rate_hz, speed_threshold)

    def recs(w: float) -> list:
        rec = make_recognizer(
            library,
            "fused",
            rate_hz=rate_hz,
            **{**dynamics, "templates": templates, "prefix_weight": w, "threshold": math.inf},
        )
        return [cmp.mode_records(rec, trials, onset_delay=delay) for trials, delay in trial_sets]

    r0, r1 = recs(0.0), recs(1.0)
    lw = likelihood_weight(r0[0], r1[0], fused_leads_per_frame(dynamics), library.dim_)
    records = [with_prefix_weight(a, prefix_components(a, b), lw["weight"]) for a, b in zip(r0, r1)]
    return {"templates": templates, "weight": lw, "records": records}


def validation_parameters(params: dict, library, fit_trials: Sequence, rate_hz: float, speed_threshold: float) -> dict:
    """Factory parameters for scoring validation trials: prefix ``templates`` (which, deployed, hold every
    training trial, the validation ones too) replaced by templates of the gradient-training demonstrations
    ``fit_trials`` (``rate_hz`` in Hz, ``speed_threshold`` in m/s); other parameters unchanged."""
    if params.get("templates") is None:
        return params
    return {**params, "templates": PrefixTemplates.fit(fit_trials, library.behaviours_, rate_hz, speed_threshold)}


def calibrate_fused(library, train_trials: Sequence, rate_hz: float, dynamics: dict | None = None) -> dict:
    """Everything mode ``fused`` needs, chosen on the library's stored validation split only.

    Templates from the gradient-training demonstrations score the validation demonstrations at weights 0 and 1;
    :func:`likelihood_weight` gives the prefix weight and the validation HM the threshold (see
    :func:`fused_validation`); the deployed templates are then fitted on every training trial. ``dynamics``: the
    re-anchored parameters (default: the recommended ones). Returns ``{"templates", "prefix_weight",
    "threshold", "parameters", "report"}``; ``parameters`` are the factory's for
    ``make_recognizer(library, "fused", rate_hz=rate_hz, **parameters)``.
    """
    from dmp_recognition.evaluation import comparison as cmp
    from dmp_recognition.recognition.modes import RECOMMENDED_PARAMETERS
    from dmp_recognition.recognition.recognizer import model_speed_threshold

    dyn = dict(dynamics or {k: v for k, v in RECOMMENDED_PARAMETERS.items() if k != "threshold"})
    speed = model_speed_threshold(library)
    fit, val = cmp.validation_split(library, train_trials)
    fv = fused_validation(library, fit, [(val, 0)], rate_hz, dyn, speed)
    lw = fv["weight"]
    op = cmp.choose_threshold(fv["records"][0])
    templates = PrefixTemplates.fit(train_trials, library.behaviours_, rate_hz, speed)
    params = {**dyn, "templates": templates, "prefix_weight": lw["weight"], "threshold": float(op["threshold"])}
    report = {
        **lw,
        "validation": {k: op[k] for k in ("accuracy", "earliness_all", "hm") if k in op},
        "validation_trials": len(val),
    }
    return {
        "templates": templates,
        "prefix_weight": lw["weight"],
        "threshold": float(op["threshold"]),
        "parameters": params,
        "report": report,
    }
