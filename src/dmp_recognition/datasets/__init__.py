"""Data sets: the on-disk trial format, the generated reaching experiment, and LASA handwriting."""

from dmp_recognition.datasets.trials import Trial, TrialSet, read_trials, write_trials

__all__ = ["Trial", "TrialSet", "read_trials", "write_trials"]
