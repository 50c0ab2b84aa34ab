"""Evaluation: early-classification metrics (A, E, HM), Upsilon sweeps, forced-decision accuracy, the
paper's figures and the reproduction report."""
