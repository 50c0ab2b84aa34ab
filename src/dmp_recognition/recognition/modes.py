"""Recognizer modes: named configurations of the online recognizer, built by :func:`make_recognizer`.

The ROS recognizer node selects one with its ``mode`` rosparam; ``python -m dmp_recognition.cli.compare``
measures them side by side. Every mode runs frame by frame at the mocap rate on the batched rollout.

=================  ==========================================================================================
mode               configuration and parameters (defaults)
=================  ==========================================================================================
``paper``          Akgun et al. 2010 exactly: open-loop rollout from the onset state, Euclidean error summed
                   over frames (eq. 6), softmax signals (eq. 7), Upsilon rule.
                   ``threshold`` (1.9).
``reanchored``     Re-anchored prediction: from every observed state each hypothesis predicts ``horizon``
                   frames ahead; the Euclidean error of each prediction is added when its frame arrives.
                   ``threshold`` (1.9), ``horizon`` (10 frames), ``leads`` ("all": leads 1..H; "last": H),
                   ``integrator`` ("rk4" | "midpoint"), ``tempos`` ((1.0,): a time-scale grid per hypothesis)
                   and ``tempo_pooling`` ("hypothesis": each at its best tempo; "shared": all at the tempo of
                   the best hypothesis).
``calibrated``     Re-anchored prediction scored by the negative log-likelihood under a residual noise model
                   per behaviour, lead and progress, fitted on held-out training demonstrations and
                   temperature-scaled: signals are posteriors, ``threshold`` is a posterior odds ratio.
                   ``calibration`` (a :class:`ResidualNoiseModel` or the path of its JSON file, required),
                   ``threshold`` (19: 95 % vs 5 %), ``horizon`` (the calibration's), ``leads``, ``integrator``.
``tempo``          ``calibrated`` with a grid of time-scales per hypothesis (best tempo per hypothesis).
                   ``tempos`` ((0.7, 0.85, 1.0, 1.2, 1.4)) and the parameters of ``calibrated``.
``reject``         ``calibrated`` (or ``tempo`` with ``tempos``) plus the reject option: "no known action" when
                   the best hypothesis' chi^2 per degree of freedom exceeds ``reject_threshold`` (required
                   unless the calibration file has one; averaged over ``reject_window`` (10) frames) after
                   ``reject_min_predictions`` (20) predictions. ``score`` ("nll"; "euclidean": the scores
                   and threshold of ``reanchored``, the noise model only gives the fit statistic).
                   ``score_horizon`` (None: all leads; else only leads <= it are scored, the longer leads of
                   ``horizon`` only feed the fit), ``fit_min_lead`` (1: leads >= it feed the fit),
                   ``retract`` (False; True: a poor fit after the decision still sets ``rejected``).
=================  ==========================================================================================

Every mode but ``paper`` also takes ``tempo_pooling`` ("hypothesis" | "shared", see ``reanchored``),
``onset_prior`` (an :class:`~dmp_recognition.recognition.onset_prior.OnsetPrior` or the path of its JSON file;
default None = no prior) and ``onset_prior_weight`` (1.0): each hypothesis starts
with that weight times the prior cost (nats) of the onset position relative to its object, the ``p(x0 | b, o)``
factor of a generative score (:mod:`~dmp_recognition.recognition.onset_prior`); and ``rest_check`` (a calibrated
:class:`~dmp_recognition.recognition.rest_check.RestCheck` or the path of its JSON file; default None): when the
motion ends, "no known action" if the hand rests where no known behaviour ends
(:mod:`~dmp_recognition.recognition.rest_check`).

Unknown modes and parameters raise :class:`ModeError` naming the valid ones.

Recommended (docs/comparison/report.md; the best mode by validation HM averaged over the clean and stressed
validation demonstrations): ``reanchored`` with ``horizon=3``, ``integrator="midpoint"``,
``tempos=(0.75, 1.0, 1.33)``, ``tempo_pooling="shared"`` and ``threshold`` 1.035 on a trajectory fine-tuned library
(``BehaviourLibrary(rollout_epochs=200)``, build/models/reaching_rollout200 = test/data/model_reaching_ft), with the
rest check (``rest_check``, test/data/rest_check_reaching.json): reaching test A 70.0 %, E 33.3 %, HM 0.683 (paper
mode at 1.9: HM 0.464; 1-NN DTW 0.665), no accuracy lost under the stress variants, and with one behaviour left out
every trial of it ends rejected and no known one does. On LASA add the onset prior (``reanchored``, horizon 15,
weight 0.1): 96.2 % at 19.6 % of the motion at the accuracy-first operating point. Run it with single-threaded BLAS
(``OPENBLAS_NUM_THREADS=1``): its products are small and multi-threaded BLAS only adds contention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from dmp_recognition.recognition.recognizer import OnlineRecognizer, RecognizerInputError

PAPER_THRESHOLD = 1.9
CALIBRATED_THRESHOLD = 19.0  # posterior odds 95 : 5
COMMON_PARAMETERS = {"onset_prior": None, "onset_prior_weight": 1.0, "rest_check": None,  # every mode but paper
                       "tempo_pooling": "hypothesis"}


class ModeError(RecognizerInputError):
    """Unknown recognizer mode, unknown parameter, or a parameter value the mode cannot use."""


@dataclass(frozen=True)
class ModeInfo:
    """A registered mode: name, one-line description, accepted parameters with their defaults."""

    name: str
    description: str
    parameters: dict


MODES = {
    "paper": ModeInfo("paper", "Akgun et al. 2010: open-loop from onset, summed Euclidean error, Upsilon rule",
                      {"threshold": PAPER_THRESHOLD, "rate_hz": 30.0}),
    "reanchored": ModeInfo("reanchored", "predict `horizon` frames ahead from every observed state, Euclidean error",
                           {"threshold": PAPER_THRESHOLD, "horizon": 10, "leads": "all", "integrator": "rk4",
                            "tempos": (1.0,), "rate_hz": 30.0, **COMMON_PARAMETERS}),
    "calibrated": ModeInfo("calibrated", "re-anchored prediction, NLL under a fitted residual noise model; odds rule",
                           {"calibration": None, "threshold": CALIBRATED_THRESHOLD, "horizon": None, "leads": None,
                            "integrator": "rk4", "rate_hz": 30.0, **COMMON_PARAMETERS}),
    "tempo": ModeInfo("tempo", "calibrated + a grid of time-scales per hypothesis",
                      {"calibration": None, "threshold": CALIBRATED_THRESHOLD, "horizon": None, "leads": None,
                       "integrator": "rk4", "tempos": (0.7, 0.85, 1.0, 1.2, 1.4), "rate_hz": 30.0,
                       **COMMON_PARAMETERS}),
    "reject": ModeInfo("reject", "calibrated (or tempo) + 'no known action' when the best fit is too poor",
                       {"calibration": None, "threshold": CALIBRATED_THRESHOLD, "horizon": None, "leads": None,
                        "integrator": "rk4", "tempos": (1.0,), "reject_threshold": None,
                        "reject_min_predictions": 20, "reject_window": 10.0, "score": "nll",
                        "score_horizon": None, "fit_min_lead": 1, "retract": False, "rate_hz": 30.0,
                        **COMMON_PARAMETERS}),
}


def mode_names() -> list:
    """Names of the registered modes."""
    return list(MODES)


def describe_modes() -> str:
    """Human-readable list of the modes and their parameters (for ``--help`` texts and logs)."""
    return "\n".join(f"{m.name}: {m.description}; parameters "
                     + ", ".join(f"{k}={v!r}" for k, v in m.parameters.items()) for m in MODES.values())


def _calibration(value):
    from dmp_recognition.recognition.likelihood import ResidualNoiseModel

    if value is None:
        raise ModeError("this mode needs `calibration`: a ResidualNoiseModel or the path of its JSON file "
                        "(written by python -m dmp_recognition.cli.compare)")
    if isinstance(value, ResidualNoiseModel):
        return value
    if isinstance(value, (str, Path)):
        return ResidualNoiseModel.load(value)
    raise ModeError(f"calibration must be a ResidualNoiseModel or a path, got {type(value).__name__}")


def make_recognizer(library, mode: str = "paper", **params) -> OnlineRecognizer:
    """Build the online recognizer of ``mode`` (see the module docstring for names and parameters).

    Parameters
    ----------
    library : BehaviourLibrary
        Learned behaviours.
    mode : str, optional (default: "paper")
        One of :func:`mode_names`.
    **params
        Parameters of the mode; ``None`` values take the default.

    Returns
    -------
    OnlineRecognizer
        ``paper`` gives exactly the paper-mode :class:`OnlineRecognizer`; the others an
        :class:`~dmp_recognition.recognition.extended.ExtendedRecognizer`.
    """
    if mode not in MODES:
        raise ModeError(f"unknown recognizer mode {mode!r}; choose from {mode_names()}")
    info = MODES[mode]
    unknown = sorted(set(params) - set(info.parameters))
    if unknown:
        raise ModeError(f"mode {mode!r} has no parameter(s) {unknown}; it accepts {sorted(info.parameters)}")
    p = dict(info.parameters)
    p.update({k: v for k, v in params.items() if v is not None})
    rate = float(p["rate_hz"])
    if "onset_prior_weight" in p:
        try:
            weight = float(p["onset_prior_weight"])
        except (TypeError, ValueError):
            weight = math.nan
        if not (math.isfinite(weight) and weight >= 0):
            raise ModeError(f"mode {mode!r}: onset_prior_weight must be a number >= 0, got {p['onset_prior_weight']!r}")
    if mode == "paper":
        return OnlineRecognizer(library, threshold=float(p["threshold"]), rate_hz=rate)

    from dmp_recognition.recognition.error_models import EuclideanError
    from dmp_recognition.recognition.extended import ExtendedRecognizer
    from dmp_recognition.recognition.reanchored import ReanchoredError, ReanchoredRollout
    from dmp_recognition.recognition.tempo import TempoError

    try:
        if mode == "reanchored":
            policy = ReanchoredRollout(horizon=int(p["horizon"]), leads=p["leads"], dt=1.0 / rate,
                                       integrator=p["integrator"], tempos=p["tempos"])
            return ExtendedRecognizer(library, threshold=float(p["threshold"]), rollout_policy=policy,
                                      error_model=EuclideanError(), rate_hz=rate, onset_prior=p["onset_prior"],
                                      onset_prior_weight=float(p["onset_prior_weight"]), rest_check=p["rest_check"],
                                      tempo_pooling=p["tempo_pooling"])
        from dmp_recognition.recognition.likelihood import CalibratedError

        if p.get("score", "nll") not in CalibratedError.SCORES:
            raise ModeError(f"mode {mode!r}: score must be one of {CalibratedError.SCORES}, got {p['score']!r}")

        noise = _calibration(p["calibration"])
        horizon = int(p["horizon"] or noise.policy.get("horizon") or noise.max_lead)
        leads = p["leads"] or noise.policy.get("leads", "all")
        tempos = p.get("tempos", (1.0,))
        policy = ReanchoredRollout(horizon=horizon, leads=leads, dt=1.0 / rate, tempos=tempos,
                                   integrator=p["integrator"])
        reject = math.inf
        if mode == "reject":
            reject = p["reject_threshold"] or noise.report.get("reject_threshold")
            if reject is None:
                raise ModeError("mode 'reject' needs `reject_threshold` (chi^2 per dof) or a calibration file "
                                "that stores one")
        return ExtendedRecognizer(library, threshold=float(p["threshold"]), rollout_policy=policy,
                                  error_model=CalibratedError(noise, score=p.get("score", "nll")), rate_hz=rate,
                                  reject_threshold=float(reject),
                                  reject_min_predictions=int(p.get("reject_min_predictions", 20)),
                                  reject_window=float(p.get("reject_window", 10.0)),
                                  score_horizon=p.get("score_horizon"), fit_min_lead=int(p.get("fit_min_lead", 1)),
                                  retract=bool(p.get("retract", False)), onset_prior=p["onset_prior"],
                                  onset_prior_weight=float(p["onset_prior_weight"]), rest_check=p["rest_check"],
                                  tempo_pooling=p["tempo_pooling"])
    except (ReanchoredError, TempoError, TypeError) as exc:
        raise ModeError(f"mode {mode!r}: {exc}") from None
