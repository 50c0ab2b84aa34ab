"""Shared pytest fixtures: the shipped reaching model and a small generated data set."""

from __future__ import annotations

from pathlib import Path

import pytest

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
