"""Ensembles of forcing networks: the folded network is the members' mean (float64 and as evaluated online), and
members that cannot be averaged are refused."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from dmp_recognition.dmp.ensemble import EnsembleError, ensemble_library, fold_networks
from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.dmp.network import ForcingNetwork, StackedForcing


def random_network(seed: int, hidden=(8, 8), activation="tanh", dim=3) -> ForcingNetwork:
    torch.manual_seed(seed)
    net = ForcingNetwork(dim, hidden, activation)
    rng = np.random.default_rng(seed)
    z, f = rng.normal(0.2, 0.4, (50, 2 * dim)), rng.normal(-0.1, 0.3, (50, dim))
    net.set_normalisation(z, f)  # non-trivial standardisation, folded by the ensemble
    return net.eval()


@pytest.mark.parametrize("hidden", [(6,), (8, 8), (5, 7, 4)])
@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_folded_network_is_the_members_mean(hidden, activation):
    nets = [random_network(s, hidden, activation) for s in (1, 2, 3)]
    folded = fold_networks(nets)
    assert folded.hidden == tuple(3 * w for w in hidden)
    z = torch.randn(200, 6, dtype=torch.float64)
    with torch.no_grad():
        mean = sum(n(z) for n in nets) / 3
        assert float((folded(z) - mean).abs().max()) < 1e-12
        assert float((nets[0](z) - mean).abs().max()) > 1e-3  # the members differ: the mean is not trivial


def test_folded_network_evaluated_online_is_the_members_mean():
    """The online evaluation (float32, logistic form, batched over behaviours) of the folded networks."""
    members = [[random_network(10 * b + s) for b in range(2)] for s in range(3)]
    folded = StackedForcing([fold_networks([m[b] for m in members]) for b in range(2)])
    z = np.random.default_rng(0).normal(0.0, 0.3, (2, 40, 6))
    mean = sum(StackedForcing(m)(z) for m in members) / 3
    np.testing.assert_allclose(folded(z), mean, rtol=0, atol=2e-6 * np.abs(mean).max())


def fake_library(seed: int, split=("a", "b"), behaviours=("R", "L"), hidden=(8, 8)) -> BehaviourLibrary:
    lib = BehaviourLibrary(hidden=hidden, progress=False, init_seed=seed)
    lib.behaviours_, lib.dim_ = list(behaviours), 3
    lib.networks_ = {b: random_network(seed * 10 + i, hidden) for i, b in enumerate(behaviours)}
    lib.training_report_ = {"behaviours": {b: {"validation_ids": list(split)} for b in behaviours}}
    return lib


def test_ensemble_library_averages_every_behaviour_and_says_so():
    libs = [fake_library(s) for s in (4, 5)]
    ens = ensemble_library(libs)
    assert ens.hidden == (16, 16) and ens.training_report_["ensemble"] == {"members": 2, "init_seeds": [4, 5]}
    assert ens.validation_ids() == libs[0].validation_ids()
    z = torch.randn(30, 6, dtype=torch.float64)
    with torch.no_grad():
        for b in ("R", "L"):
            mean = (libs[0].networks_[b](z) + libs[1].networks_[b](z)) / 2
            assert float((ens.networks_[b](z) - mean).abs().max()) < 1e-12
    assert libs[0].hidden == (8, 8) and "ensemble" not in libs[0].training_report_  # members untouched


@pytest.mark.parametrize(
    "other, message",
    [
        (dict(split=("a", "c")), "validation split"),
        (dict(behaviours=("R", "D")), "behaviours"),
        (dict(hidden=(4, 4)), "hidden widths"),
    ],
)
def test_members_that_cannot_be_averaged_are_refused(other, message):
    with pytest.raises(EnsembleError, match=message):
        ensemble_library([fake_library(1), fake_library(2, **other)])


def test_a_fold_that_does_not_reproduce_the_mean_is_refused(monkeypatch):
    import dmp_recognition.dmp.ensemble as en

    real = en.fold_networks

    def broken(nets):
        out = real(nets)
        with torch.no_grad():
            out.net[-1].bias.add_(1e-3)
        return out

    monkeypatch.setattr(en, "fold_networks", broken)
    with pytest.raises(EnsembleError, match="differs from the members' mean"):
        en.ensemble_library([fake_library(1), copy.deepcopy(fake_library(2))])


@pytest.mark.parametrize("states", [5, 40])  # below and above TORCH_MIN_STATES: numpy's and torch's products
def test_an_ensemble_is_evaluated_member_by_member_with_the_dense_result(states):
    members = [[random_network(10 * b + s) for b in range(2)] for s in range(3)]
    folded = [fold_networks([m[b] for m in members]) for b in range(2)]
    dense, split = StackedForcing(folded), StackedForcing(folded, members=3)
    assert (dense.members, split.members, split.m) == (1, 3, 6)
    z = np.random.default_rng(1).normal(0.0, 0.3, (2, states, 6))
    want = dense(z)
    scale = np.abs(want).max()
    np.testing.assert_allclose(split(z), want, rtol=0, atol=2e-6 * scale)
    bufs = split.buffers(states)  # the steppers' path: component-major buffers
    bufs.input[...] = np.swapaxes(z, 1, 2)
    got = split.forward_components(bufs)
    assert got.shape == (2, 3, states)
    np.testing.assert_allclose(np.swapaxes(got, 1, 2), split(z), rtol=0, atol=1e-7 * scale)


def test_a_network_that_is_no_longer_block_diagonal_is_evaluated_densely():
    folded = fold_networks([random_network(s) for s in range(3)])
    with torch.no_grad():
        folded.net[2].weight[0, -1] = 0.5  # one weight across two members' blocks (e.g. trained further)
    stacked = StackedForcing([folded], members=3)
    assert stacked.members == 1
    z = np.random.default_rng(2).normal(0.0, 0.3, (1, 20, 6))
    np.testing.assert_array_equal(stacked(z), StackedForcing([folded])(z))
    assert StackedForcing([random_network(7)], members=2).members == 1  # standardised: not a fold


def test_an_ensemble_library_evaluates_its_members_in_the_recognizer():
    from dmp_recognition.recognition.modes import make_recognizer

    ens = ensemble_library([fake_library(s) for s in (4, 5, 6)])
    assert ens.stacked.members == 3
    dense = copy.deepcopy(ens)
    dense.training_report_.pop("ensemble")
    dense._stacked = None
    assert dense.stacked.members == 1
    objects = {"A": np.array([0.45, 0.17, 1.15]), "B": np.array([0.45, -0.17, 1.15])}
    x0, v0, dt = np.array([0.1, -0.25, 0.95]), np.array([0.35, 0.05, 0.12]), 1 / 30
    errors = []
    for lib in (ens, dense):
        rec = make_recognizer(lib, "reanchored", horizon=3, threshold=float("inf"), rate_hz=30.0)
        rec.start(0.0, x0, objects, v0)
        for k in range(1, 20):
            state = rec.update(k * dt, x0 + v0 * k * dt)
        errors.append(np.asarray(state.errors))
    np.testing.assert_allclose(errors[0], errors[1], rtol=1e-5)
    assert np.all(errors[0] > 0)
