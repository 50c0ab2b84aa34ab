"""The optimised per-frame code gives the numbers the recognizer gave before it: the shipped deployed model on
generated trials (deployed configuration, paper mode, fused, fused_reject) and a 90-hypothesis episode reproduce
the stored reference score histories (test/data/speed_reference.json, written by
test/data/make_speed_reference.py before the optimisation) to 1e-4 relative, with the same decisions and rejects."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
REFERENCE = json.loads((DATA / "speed_reference.json").read_text())
RTOL = 1e-4


def _maker():
    spec = importlib.util.spec_from_file_location("make_speed_reference", DATA / "make_speed_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def setup():
    mod = _maker()
    dep = mod.deployment()
    trials = mod.trials()
    assert [t.trial_id for t in trials] == REFERENCE["trials"]
    return mod, mod.configurations(dep), trials


def _close(got, want, what):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, what
    scale = np.maximum(np.abs(want), 1e-6)  # scores start at 0: relative to at least 1 um (paper mode, metres)
    worst = float(np.max(np.abs(got - want) / scale))
    assert worst < RTOL, f"{what}: max relative difference {worst:.2e}"


@pytest.mark.parametrize("name", sorted(REFERENCE["configurations"]))
def test_trials_match_the_reference(setup, name):
    mod, configs, trials = setup
    lib, mode, params = configs[name]
    want = REFERENCE["configurations"][name]
    got = mod.run_trials(lib, mode, params, trials)
    for g, w in zip(got, want["trials"]):
        assert g["shape"] == w["shape"]
        _close(g["errors"], w["errors"], f"{name} {w['trial']}")
        assert g["decision"] == w["decision"], f"{name} {w['trial']}"
        assert g["rejected"] == w["rejected"], f"{name} {w['trial']}"
    if "many_objects" in want:
        many = mod.many_objects_episode(lib, mode, params)
        assert len(many["errors"]) == len(want["many_objects"]["errors"])
        _close(many["errors"], want["many_objects"]["errors"], f"{name} {mod.MANY_OBJECTS} objects")


def test_reference_has_decisions_and_a_reject():
    """The reference exercises what must not change: decisions at different frames and a rejected episode."""
    rows = [t for c in REFERENCE["configurations"].values() for t in c["trials"]]
    assert sum(r["decision"] is not None for r in rows) >= 6
    assert any(r["rejected"] for r in rows)
    assert len({r["decision"][2] for r in rows if r["decision"]}) >= 4
