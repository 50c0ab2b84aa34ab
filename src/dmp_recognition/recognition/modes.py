"""Recognizer modes: named configurations of the online recognizer, built by
:func:`~dmp_recognition.recognition.factory.make_recognizer` (re-exported here as :func:`make_recognizer`).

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
``fused``          ``reanchored`` (recommended dynamics: horizon 3, midpoint, shared 3-tempo grid) plus
                   ``prefix_weight`` (1/m, 0) x the nearest-demonstration prefix score of ``templates``
                   (:class:`~dmp_recognition.recognition.fusion.PrefixTemplates` or their JSON file, required);
                   ``prefix_tempos`` ((0.75, 1.0, 1.33)). :func:`~dmp_recognition.recognition.fusion.
                   calibrate_fused` chooses templates, weight and threshold on the validation split.
``fused_reject``   ``fused`` plus "no known action" during the motion when the best hypothesis' per-frame NLL
                   exceeds ``reject_threshold`` x its validation curve ``reject_curve``
                   (:mod:`~dmp_recognition.recognition.cumulative_reject`); ``reject_min_frames`` (5),
                   ``hold_threshold`` (None; a ratio above it holds the decision). A deployed model folder
                   brings its calibrated curve, threshold and hold (``mode="fused_reject"``).
=================  ==========================================================================================

Every mode but ``paper`` also takes ``tempo_pooling`` ("hypothesis" | "shared", see ``reanchored``),
``onset_prior`` (an :class:`~dmp_recognition.recognition.onset_prior.OnsetPrior` or the path of its JSON file;
default None = no prior) and ``onset_prior_weight`` (1.0): each hypothesis starts
with that weight times the prior cost (nats) of the onset position relative to its object, the ``p(x0 | b, o)``
factor of a generative score (:mod:`~dmp_recognition.recognition.onset_prior`); and ``rest_check`` (a calibrated
:class:`~dmp_recognition.recognition.rest_check.RestCheck` or the path of its JSON file; default None): when the
motion ends, "no known action" if the hand rests where no known behaviour ends
(:mod:`~dmp_recognition.recognition.rest_check`).

Every mode also takes the stream's frame rate ``rate_hz`` and ``rollout_horizon`` (s): how they are applied is
in :mod:`~dmp_recognition.recognition.factory` (``horizon`` counts frames at the model's own rate).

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

from dataclasses import dataclass

from dmp_recognition.recognition.recognizer import RecognizerInputError

PAPER_THRESHOLD = 1.9
CALIBRATED_THRESHOLD = 19.0  # posterior odds 95 : 5
COMMON_PARAMETERS = {
    "onset_prior": None,
    "onset_prior_weight": 1.0,
    "rest_check": None,  # every mode but paper
    "tempo_pooling": "hypothesis",
}


class ModeError(RecognizerInputError):
    """Unknown recognizer mode, unknown parameter, or a parameter value the mode cannot use."""


@dataclass(frozen=True)
class ModeInfo:
    """A registered mode: name, one-line description, accepted parameters with their defaults."""

    name: str
    description: str
    parameters: dict


MODES = {
    "paper": ModeInfo(
        "paper",
        "Akgun et al. 2010: open-loop from onset, summed Euclidean error, Upsilon rule",
        {"threshold": PAPER_THRESHOLD},
    ),
    "reanchored": ModeInfo(
        "reanchored",
        "predict `horizon` frames ahead from every observed state, Euclidean error",
        {
            "threshold": PAPER_THRESHOLD,
            "horizon": 10,
            "leads": "all",
            "integrator": "rk4",
            "tempos": (1.0,),
            **COMMON_PARAMETERS,
        },
    ),
    "calibrated": ModeInfo(
        "calibrated",
        "re-anchored prediction, NLL under a fitted residual noise model; odds rule",
        {
            "calibration": None,
            "threshold": CALIBRATED_THRESHOLD,
            "horizon": None,
            "leads": None,
            "integrator": "rk4",
            **COMMON_PARAMETERS,
        },
    ),
    "tempo": ModeInfo(
        "tempo",
        "calibrated + a grid of time-scales per hypothesis",
        {
            "calibration": None,
            "threshold": CALIBRATED_THRESHOLD,
            "horizon": None,
            "leads": None,
            "integrator": "rk4",
            "tempos": (0.7, 0.85, 1.0, 1.2, 1.4),
            **COMMON_PARAMETERS,
        },
    ),
    "reject": ModeInfo(
        "reject",
        "calibrated (or tempo) + 'no known action' when the best fit is too poor",
        {
            "calibration": None,
            "threshold": CALIBRATED_THRESHOLD,
            "horizon": None,
            "leads": None,
            "integrator": "rk4",
            "tempos": (1.0,),
            "reject_threshold": None,
            "reject_min_predictions": 20,
            "reject_window": 10.0,
            "score": "nll",
            "score_horizon": None,
            "fit_min_lead": 1,
            "retract": False,
            **COMMON_PARAMETERS,
        },
    ),
    "fused": ModeInfo(
        "fused",
        "re-anchored (recommended dynamics) + prefix_weight x nearest-demonstration prefix "
        "score (recognition/fusion.py)",
        {
            "templates": None,
            "prefix_weight": 0.0,
            "prefix_tempos": (0.75, 1.0, 1.33),
            "threshold": PAPER_THRESHOLD,
            "horizon": 3,
            "leads": "all",
            "integrator": "midpoint",
            "tempos": (0.75, 1.0, 1.33),
            **COMMON_PARAMETERS,
            "tempo_pooling": "shared",
        },
    ),
    "fused_reject": ModeInfo(
        "fused_reject",
        "fused + 'no known action' during the motion when the best hypothesis' "
        "per-frame NLL exceeds its validation curve (recognition/cumulative_reject.py)",
        {
            "templates": None,
            "prefix_weight": 0.0,
            "prefix_tempos": (0.75, 1.0, 1.33),
            "reject_curve": None,
            "reject_threshold": None,
            "reject_min_frames": 5,
            "hold_threshold": None,
            "threshold": PAPER_THRESHOLD,
            "horizon": 3,
            "leads": "all",
            "integrator": "midpoint",
            "tempos": (0.75, 1.0, 1.33),
            **COMMON_PARAMETERS,
            "tempo_pooling": "shared",
        },
    ),
}


RECOMMENDED_MODE = "reanchored"
RECOMMENDED_PARAMETERS = {
    "threshold": 1.035,
    "horizon": 3,
    "leads": "all",
    "integrator": "midpoint",
    "tempos": (0.75, 1.0, 1.33),
    "tempo_pooling": "shared",
}
REST_CHECK_FILE = "rest_check.json"  # a model folder's rest check, used by the recommended configuration if present


def recommended(model_folder=None) -> tuple[str, dict]:
    """(mode, parameters) of the recommended configuration (see above); with the rest check of
    ``model_folder/rest_check.json`` when that file exists."""
    from pathlib import Path

    params = dict(RECOMMENDED_PARAMETERS)
    if model_folder is not None and (Path(model_folder) / REST_CHECK_FILE).is_file():
        params["rest_check"] = str(Path(model_folder) / REST_CHECK_FILE)
    return RECOMMENDED_MODE, params


def mode_names() -> list:
    """Names of the registered modes."""
    return list(MODES)


def describe_modes() -> str:
    """Human-readable list of the modes and their parameters (for ``--help`` texts and logs)."""
    return "\n".join(
        f"{m.name}: {m.description}; parameters " + ", ".join(f"{k}={v!r}" for k, v in m.parameters.items())
        for m in MODES.values()
    )


def make_recognizer(library, mode: str = "paper", **params):
    """The recognizer of ``mode``: :func:`dmp_recognition.recognition.factory.make_recognizer` (the one
    factory; ``rate_hz`` in Hz, ``rollout_horizon`` in s, and the mode's parameters)."""
    from dmp_recognition.recognition.factory import make_recognizer as build

    return build(library, mode, **params)


__all__ = ["MODES", "ModeError", "ModeInfo", "describe_modes", "make_recognizer", "mode_names"]
