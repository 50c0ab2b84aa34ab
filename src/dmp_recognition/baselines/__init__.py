"""Baselines for early classification of trajectory prefixes, on the same trials as the recognizer modes:
1-NN DTW (dtaidistance), class-wise k-NN on Euclidean prefixes, and a per-frame Gaussian prefix template."""

from dmp_recognition.baselines.prefix import (
    BaselineError,
    DTWNearestNeighbour,
    EuclideanKNN,
    GaussianPrefix,
    PrefixBaseline,
    motion_of_trial,
)

__all__ = [
    "BaselineError",
    "DTWNearestNeighbour",
    "EuclideanKNN",
    "GaussianPrefix",
    "PrefixBaseline",
    "motion_of_trial",
]
