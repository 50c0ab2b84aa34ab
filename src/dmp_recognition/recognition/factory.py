"""The one recognizer factory: a mode name, its parameters and the stream's rate -> an online recognizer.

Every caller builds its recognizer here: the ROS node (``~mode``, ``~mode_params``, ``~rollout_rate_hz``,
``~rollout_horizon``), the ``evaluate`` / ``reproduce`` / ``compare`` command lines and the experiments of
:mod:`dmp_recognition.evaluation`. The modes and their parameters are listed in
:mod:`dmp_recognition.recognition.modes` (and docs/modes.md).

Rate
----
``rate_hz`` is the rate of the stream the recognizer will see (Hz): a manifest's ``rate_hz``, the node's
``~rollout_rate_hz``, or measured from the timestamps (:func:`dmp_recognition.preprocessing.stream_rate`).
The library knows the rate it was trained at (``library.rate_hz_``; 30 Hz for models written before rates
were stored). Everything the modes count in frames is counted in frames *of the model's rate* and converted:

- the prediction horizon ``horizon`` (frames at the model's rate) becomes ``round(horizon * rate / model rate)``
  stream frames, so it predicts the same time ahead;
- the causal velocity fit keeps its time span (5 frames at the model's rate);
- every frame's cost is scaled by ``model rate / rate`` (and, when every lead is scored, by the ratio of the
  horizons), so that a score is the same sum it would be at the model's rate and thresholds keep their meaning.

At the model's rate every factor is 1 and the recognizer computes exactly what it did before rates were data.
Calibrated noise models are fitted per lead at one rate: a calibration used at another rate is an error (fit it
on demonstrations at the stream's rate).

Deployed model folders
----------------------
:func:`from_model_folder` builds the recognizer of a deployed model folder (written by
``python -m dmp_recognition.cli.train``; :mod:`dmp_recognition.recognition.deployment`): its mode, parameters,
threshold, library and model files as chosen on its validation split (for a ``fused`` configuration its
prefix templates, ``prefix_templates.json``), unless ``mode`` says otherwise (``mode="paper"``: the paper's
method on the regression-trained library).

Horizon
-------
``rollout_horizon`` (s, optional) is honoured by every mode: in ``paper`` mode it is how far ahead the open-loop
rollout is simulated at onset (extended on demand: a latency knob, results do not change); in the re-anchored
modes it is the prediction horizon in seconds (``round(rollout_horizon * rate_hz)`` frames), given instead of
``horizon`` (both at once is an error).
"""

from __future__ import annotations

import math
from pathlib import Path

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.modes import MODES, ModeError, mode_names
from dmp_recognition.recognition.recognizer import OnlineRecognizer

LEGACY_RATE_HZ = 30.0  # rate of the models written before the library stored its own (every one was 30 Hz)
DEFAULT_ROLLOUT_HORIZON_S = 1.0  # paper mode: seconds simulated at onset (extended on demand)


def model_rate(library) -> float:
    """Frame rate (Hz) of the demonstrations the library was trained on (30 Hz for older models)."""
    rate = getattr(library, "rate_hz_", None)
    return float(rate) if rate else LEGACY_RATE_HZ


def _positive(name: str, value, mode: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise ModeError(f"mode {mode!r}: {name} must be a positive number, got {value!r}")
    return x


def _parameters(mode: str, params: dict) -> dict:
    """The mode's defaults overridden by ``params`` (None = default); unknown modes and parameters raise."""
    if mode not in MODES:
        raise ModeError(f"unknown recognizer mode {mode!r}; choose from {mode_names()}")
    info = MODES[mode]
    unknown = sorted(set(params) - set(info.parameters))
    if unknown:
        raise ModeError(f"mode {mode!r} has no parameter(s) {unknown}; it accepts {sorted(info.parameters)}")
    p = dict(info.parameters)
    p.update({k: v for k, v in params.items() if v is not None})
    if "onset_prior_weight" in p:
        try:
            weight = float(p["onset_prior_weight"])
        except (TypeError, ValueError):
            weight = math.nan
        if not (math.isfinite(weight) and weight >= 0):
            raise ModeError(f"mode {mode!r}: onset_prior_weight must be a number >= 0, got {p['onset_prior_weight']!r}")
    return p


def _calibration(value):
    from dmp_recognition.recognition.likelihood import ResidualNoiseModel

    if value is None:
        raise ModeError(
            "this mode needs `calibration`: a ResidualNoiseModel or the path of its JSON file "
            "(written by python -m dmp_recognition.cli.compare)"
        )
    if isinstance(value, ResidualNoiseModel):
        return value
    if isinstance(value, (str, Path)):
        return ResidualNoiseModel.load(value)
    raise ModeError(f"calibration must be a ResidualNoiseModel or a path, got {type(value).__name__}")


class _Timing:
    """Rate conversion between the model's frames and the stream's (see the module docstring)."""

    def __init__(self, library, rate_hz: float, mode: str) -> None:
        self.rate = _positive("rate_hz", rate_hz, mode)
        self.ref = model_rate(library)
        self.mode = mode
        self.ratio = self.rate / self.ref  # stream frames per model frame

    def horizon(self, frames, seconds) -> tuple[int, float]:
        """(stream frames, the same horizon in model frames) from ``frames`` (model frames) or ``seconds``."""
        if frames is not None and seconds is not None:
            raise ModeError(
                f"mode {self.mode!r}: give the horizon once, `horizon` (frames at the model's rate) "
                "or `rollout_horizon` (s)"
            )
        if seconds is not None:
            n = max(1, int(round(_positive("rollout_horizon", seconds, self.mode) * self.rate)))
            return n, n / self.ratio
        if int(frames) != frames or frames < 1:
            raise ModeError(f"mode {self.mode!r}: horizon must be a positive whole number of frames, got {frames!r}")
        return max(1, int(round(int(frames) * self.ratio))), float(int(frames))

    def score_scale(self, leads: str, stream_h: int, model_h: float) -> float:
        """Factor on each frame's cost that keeps a score the sum it is at the model's rate."""
        scale = 1.0 / self.ratio
        if leads == "all":
            scale *= model_h / stream_h
        return 1.0 if abs(scale - 1.0) < 1e-12 else scale

    def velocity_window(self) -> int:
        """Frames of the causal velocity fit at the stream's rate (the time span of 5 model frames)."""
        return max(3, 1 + int(round((pp.VELOCITY_WINDOW_FRAMES - 1) * self.ratio)))

    def check_calibration(self, noise) -> None:
        """The noise model must have been fitted at the stream's rate (its leads are frames)."""
        fitted = float(noise.policy.get("rate_hz") or self.ref)
        if abs(fitted - self.rate) > pp.RATE_TOLERANCE * self.rate:
            raise ModeError(
                f"mode {self.mode!r}: the calibration was fitted at {fitted:g} Hz but the stream runs at "
                f"{self.rate:g} Hz: fit the noise model on demonstrations at {self.rate:g} Hz"
            )


def _paper(library, p: dict, timing: _Timing, rollout_horizon) -> OnlineRecognizer:
    from dmp_recognition.recognition.error_models import EuclideanError
    from dmp_recognition.recognition.rollout_policies import OpenLoopFromOnset

    horizon_s = (
        DEFAULT_ROLLOUT_HORIZON_S if rollout_horizon is None else _positive("rollout_horizon", rollout_horizon, "paper")
    )
    policy = OpenLoopFromOnset(dt=1.0 / timing.rate, horizon=horizon_s)
    return OnlineRecognizer(
        library,
        threshold=float(p["threshold"]),
        rollout_policy=policy,
        error_model=EuclideanError(),
        rate_hz=timing.rate,
        score_scale=timing.score_scale("last", 1, 1.0),
        velocity_window=timing.velocity_window(),
    )


def _common(p: dict, timing: _Timing) -> dict:
    """Keyword arguments of :class:`ExtendedRecognizer` shared by the re-anchored modes."""
    return {
        "rate_hz": timing.rate,
        "onset_prior": p["onset_prior"],
        "onset_prior_weight": float(p["onset_prior_weight"]),
        "rest_check": p["rest_check"],
        "tempo_pooling": p["tempo_pooling"],
        "velocity_window": timing.velocity_window(),
    }


def _reanchored(library, p: dict, timing: _Timing, frames, rollout_horizon):
    from dmp_recognition.recognition.error_models import EuclideanError
    from dmp_recognition.recognition.extended import ExtendedRecognizer
    from dmp_recognition.recognition.reanchored import ReanchoredRollout

    if frames is None and rollout_horizon is None:
        frames = p["horizon"]
    H, H_model = timing.horizon(frames, rollout_horizon)
    policy = ReanchoredRollout(
        horizon=H, leads=p["leads"], dt=1.0 / timing.rate, integrator=p["integrator"], tempos=p["tempos"]
    )
    return ExtendedRecognizer(
        library,
        threshold=float(p["threshold"]),
        rollout_policy=policy,
        error_model=EuclideanError(),
        score_scale=timing.score_scale(p["leads"], H, H_model),
        **_common(p, timing),
    )


def _calibrated(library, mode: str, p: dict, timing: _Timing, frames, rollout_horizon):
    from dmp_recognition.recognition.extended import ExtendedRecognizer
    from dmp_recognition.recognition.likelihood import CalibratedError
    from dmp_recognition.recognition.reanchored import ReanchoredRollout

    if p.get("score", "nll") not in CalibratedError.SCORES:
        raise ModeError(f"mode {mode!r}: score must be one of {CalibratedError.SCORES}, got {p['score']!r}")
    noise = _calibration(p["calibration"])
    timing.check_calibration(noise)
    if frames is None and rollout_horizon is None:  # the calibration's horizon: frames at the stream's rate
        H = int(noise.policy.get("horizon") or noise.max_lead)
    else:
        H, _ = timing.horizon(frames, rollout_horizon)
    policy = ReanchoredRollout(
        horizon=H,
        leads=p["leads"] or noise.policy.get("leads", "all"),
        dt=1.0 / timing.rate,
        tempos=p.get("tempos", (1.0,)),
        integrator=p["integrator"],
    )
    reject = math.inf
    if mode == "reject":
        reject = p["reject_threshold"] or noise.report.get("reject_threshold")
        if reject is None:
            raise ModeError(
                "mode 'reject' needs `reject_threshold` (chi^2 per dof) or a calibration file that stores one"
            )
    return ExtendedRecognizer(
        library,
        threshold=float(p["threshold"]),
        rollout_policy=policy,
        error_model=CalibratedError(noise, score=p.get("score", "nll")),
        reject_threshold=float(reject),
        reject_min_predictions=int(p.get("reject_min_predictions", 20)),
        reject_window=float(p.get("reject_window", 10.0)),
        score_horizon=p.get("score_horizon"),
        fit_min_lead=int(p.get("fit_min_lead", 1)),
        retract=bool(p.get("retract", False)),
        **_common(p, timing),
    )


def _fusion_errors():
    from dmp_recognition.recognition.fusion import PrefixTemplatesError

    return PrefixTemplatesError


def make_recognizer(
    library, mode: str = "paper", *, rate_hz: float | None = None, rollout_horizon: float | None = None, **params
) -> OnlineRecognizer:
    """Build the online recognizer of ``mode`` for a stream at ``rate_hz``.

    Parameters
    ----------
    library : BehaviourLibrary
        Learned behaviours.
    mode : str, optional (default: "paper")
        One of :func:`~dmp_recognition.recognition.modes.mode_names`.
    rate_hz : float, optional (default: the model's own rate)
        Frame rate of the stream, Hz (see the module docstring).
    rollout_horizon : float, optional
        Seconds: how far ahead paper mode simulates at onset (default 1 s); the prediction horizon of the
        re-anchored modes (instead of ``horizon``).
    **params
        Parameters of the mode (``threshold`` and those listed in :mod:`~dmp_recognition.recognition.modes`);
        ``None`` values take the default.

    Returns
    -------
    OnlineRecognizer
        ``paper`` gives the paper-mode :class:`OnlineRecognizer`; the others an
        :class:`~dmp_recognition.recognition.extended.ExtendedRecognizer`.

    Raises
    ------
    ModeError
        Unknown mode or parameter, a value the mode cannot use, or a calibration fitted at another rate.
    """
    params = dict(params)
    rate = rate_hz
    frames = params.get("horizon")  # as given (None: the mode's or the calibration's default)
    p = _parameters(mode, params)
    timing = _Timing(library, model_rate(library) if rate is None else rate, mode)
    from dmp_recognition.recognition.reanchored import ReanchoredError
    from dmp_recognition.recognition.tempo import TempoError

    try:
        if mode == "paper":
            return _paper(library, p, timing, rollout_horizon)
        if mode == "reanchored":
            return _reanchored(library, p, timing, frames, rollout_horizon)
        if mode == "fused":
            from dmp_recognition.recognition.fusion import build_fused

            return build_fused(library, p, timing, frames, rollout_horizon)
        if mode == "fused_reject":
            from dmp_recognition.recognition.cumulative_reject import build_fused_reject

            return build_fused_reject(library, p, timing, frames, rollout_horizon)
        return _calibrated(library, mode, p, timing, frames, rollout_horizon)
    except (ReanchoredError, TempoError, TypeError, _fusion_errors()) as exc:
        raise ModeError(f"mode {mode!r}: {exc}") from None


def from_model_folder(
    path, *, rate_hz: float | None = None, mode: str | None = None, rollout_horizon: float | None = None, **params
) -> OnlineRecognizer:
    """Build the recognizer of a deployed model folder for a stream at ``rate_hz``.

    Parameters
    ----------
    path : path or Deployment
        Deployed model folder (``deployment.json``), or a loaded
        :class:`~dmp_recognition.recognition.deployment.Deployment`.
    rate_hz : float, optional (default: the model's own rate)
        Frame rate of the stream, Hz.
    mode : str, optional (default: None = the folder's configuration; also ``"deployed"``)
        ``"paper"``: paper mode on the regression-trained library (threshold 1.9); another mode: its defaults on
        the deployed configuration's library.
    rollout_horizon : float, optional
        Seconds (see :func:`make_recognizer`).
    **params
        Override the configuration's parameters (e.g. ``threshold``); ``None`` values are ignored.

    Raises
    ------
    DeploymentError
        The folder is not a deployed folder, or a part is missing or corrupt (one line naming it).
    ModeError
        A parameter the mode cannot use.
    """
    from dmp_recognition.recognition.deployment import Deployment

    dep = path if isinstance(path, Deployment) else Deployment.load(path)
    library, resolved, p = dep.resolve(mode)
    p.update({k: v for k, v in params.items() if v is not None})
    return make_recognizer(library, resolved, rate_hz=rate_hz, rollout_horizon=rollout_horizon, **p)
