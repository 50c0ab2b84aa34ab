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


@pytest.mark.parametrize("hidden", [(), (16,), (32, 32), (8, 8, 8)])
@pytest.mark.parametrize("N", [10, 300])  # below and above TORCH_MIN_STATES: numpy and torch products
def test_stacked_forcing_equals_the_torch_modules(hidden, N):
    import torch

    from dmp_recognition.dmp.network import TORCH_MIN_STATES, ForcingNetwork, StackedForcing

    assert 10 < TORCH_MIN_STATES <= 300
    torch.manual_seed(len(hidden))
    nets = [ForcingNetwork(3, hidden) for _ in range(3)]
    rng = np.random.default_rng(0)
    for net in nets:
        net.set_normalisation(rng.normal(0, 0.3, (50, 6)), rng.normal(0, 0.2, (50, 3)))
    z = rng.normal(0, 0.3, (3, N, 6))
    with torch.no_grad():
        want = np.stack([net(torch.as_tensor(z[i])).numpy() for i, net in enumerate(nets)])
    got = StackedForcing(nets)(z)
    assert got.shape == (3, N, 3)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)  # float32 layers


@pytest.mark.parametrize("hidden", [(16,), (32, 32), (8, 8, 8)])
def test_logistic_form_is_the_same_function(hidden):
    """The torch path's logistic layers (tanh(a) = 2 sigma(2 a) - 1 folded into the weights) compute the tanh
    network's function: in float64 the two agree to rounding, and with no hidden layer nothing changes."""
    from dmp_recognition.dmp.network import logistic_form

    rng = np.random.default_rng(len(hidden))
    widths = [7, *hidden, 3]
    ws = [rng.normal(0, 1.0, (2, a, b)) for a, b in zip(widths[:-1], widths[1:])]
    bs = [rng.normal(0, 1.0, (2, 1, b)) for b in widths[1:]]
    z = rng.normal(0, 2.0, (2, 50, 7))

    def run(weights, biases, act):
        h = z
        for k, (w, b) in enumerate(zip(weights, biases)):
            h = h @ w + b
            if k < len(weights) - 1:
                h = act(h)
        return h

    want = run(ws, bs, np.tanh)
    lw, lb = logistic_form(ws, bs)
    got = run(lw, lb, lambda a: 1.0 / (1.0 + np.exp(-a)))
    assert np.abs(want).max() > 1.0  # a non-trivial function
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    assert not np.allclose(lw[0], ws[0])  # the weights did change
    w1, b1 = logistic_form(ws[:1], bs[:1])
    np.testing.assert_array_equal(w1[0], ws[0])
    np.testing.assert_array_equal(b1[0], bs[0])


@pytest.mark.parametrize("integrator", ["rk4", "midpoint"])
def test_stepper_is_bit_identical_with_torch_products(integrator):
    """As test_modes_fastpath's bit-identity test, with enough states per network for the torch products."""
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.dmp.network import TORCH_MIN_STATES
    from dmp_recognition.recognition.reanchored import FusedStepper
    from dmp_recognition.recognition.tempo import INTEGRATORS

    lib = BehaviourLibrary.load(DATA / "model_reaching")
    rng = np.random.default_rng(1)
    m, N, dim = 3, TORCH_MIN_STATES + 37, 3
    x, u = rng.normal(0, 0.2, (m, N, dim)), rng.normal(0, 0.4, (m, N, dim))
    h = np.linspace(0.7, 1.4, N)[None, :, None] / 30.0
    st = FusedStepper(lib.stacked, m, N, dim, h, lib.K, lib.D, integrator)
    y = np.concatenate([x, u], axis=-1)
    for _ in range(4):
        st.step(y)
        x, u = INTEGRATORS[integrator](lib.stacked, x, u, h, lib.K, lib.D)
        np.testing.assert_array_equal(y[..., :dim], x)
        np.testing.assert_array_equal(y[..., dim:], u)


def test_euclidean_distances_equal_the_generic_error_path(setup):
    """The recognizer's shortcut (``predict_distances`` for the Euclidean error) gives the scores of the generic
    path (world-frame predictions through ``EuclideanError.cost``, here forced by a subclass of the error) bit for
    bit, as the calibrated error's Euclidean score does (test_modes_registry)."""
    from dmp_recognition.recognition.error_models import EuclideanError
    from dmp_recognition.recognition.extended import ExtendedRecognizer
    from dmp_recognition.recognition.reanchored import ReanchoredRollout
    from dmp_recognition.recognition.recognizer import recognize_trial

    class GenericEuclidean(EuclideanError):
        pass

    _, configs, trials = setup
    lib = configs["deployed"][0]
    for leads in ("all", "last"):
        runs = []
        for err in (EuclideanError, GenericEuclidean):
            pol = ReanchoredRollout(horizon=4, leads=leads, tempos=(0.8, 1.0, 1.25), integrator="midpoint")
            rec = ExtendedRecognizer(lib, threshold=np.inf, rollout_policy=pol, error_model=err())
            runs.append([recognize_trial(rec, tr).errors for tr in trials])
        for a, b in zip(*runs):
            assert a.shape == b.shape and np.all(a[-1] > 0)
            np.testing.assert_array_equal(a, b)
