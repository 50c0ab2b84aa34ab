"""Shared pytest fixtures: the shipped reaching model and a small generated data set.

Every test process, and every program a test starts, uses one BLAS / OpenMP thread (unless the environment says
otherwise): the tests run on one pytest-xdist worker per CPU, and torch's default of a thread per CPU in each
worker made training tests 10-15x slower (threads spinning against each other, not work), as the recognizer node
and the benchmarks already avoid."""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402  (after the thread settings)

import pytest  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def reaching_model():
    """Behaviour library trained on the generated reaching set (train split, seed 2010), shipped in test/data."""
    from dmp_recognition.dmp.library import BehaviourLibrary

    return BehaviourLibrary.load(DATA / "model_reaching")


@pytest.fixture(scope="session")
def reaching_set():
    """The generated reaching set (seed 2010), the one the shipped model was trained on."""
    from dmp_recognition.datasets.reaching import generate_reaching

    return generate_reaching(seed=2010)
