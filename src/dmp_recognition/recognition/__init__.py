"""Online recognition (paper section 3.4): simulate m behaviours x n objects, accumulate errors (eq. 6),
recognition signals (eq. 7) and the Upsilon ratio rule."""

from dmp_recognition.recognition.error_models import ErrorModel, EuclideanError
from dmp_recognition.recognition.recognizer import (
    Decision,
    FrameOrderError,
    OnlineRecognizer,
    RecognitionResult,
    RecognitionState,
    RecognizerInputError,
    recognize_trial,
)
from dmp_recognition.recognition.rollout_policies import OpenLoopFromOnset, RolloutPolicy
from dmp_recognition.recognition.signals import first_decision_frame, recognition_signals, upsilon_rule

__all__ = [
    "Decision",
    "ErrorModel",
    "EuclideanError",
    "FrameOrderError",
    "OnlineRecognizer",
    "OpenLoopFromOnset",
    "RecognitionResult",
    "RecognitionState",
    "RecognizerInputError",
    "RolloutPolicy",
    "first_decision_frame",
    "recognition_signals",
    "recognize_trial",
    "upsilon_rule",
]
