"""Multi-step fine-tuning (dmp/multistep.py): it lowers the error the re-anchored recognizer scores, keeps the
validation split, matches the numpy integrators, refuses bad parameters and is reachable from ``train``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dmp_recognition.cli import train
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.trials import write_trials
from dmp_recognition.dmp.library import BehaviourLibrary, DemonstrationError, demonstrations_from_trials
from dmp_recognition.dmp.multistep import (
    main,
    multistep_finetuned,
    multistep_windows,
    torch_predictions,
)
from dmp_recognition.recognition.tempo import INTEGRATORS

pytestmark = pytest.mark.training  # every test here trains networks (or uses a fixture that does)


@pytest.fixture(scope="module")
def demos():
    return demonstrations_from_trials(generate_reaching(ReachingParameters(repetitions=3), seed=5).train)


@pytest.fixture(scope="module")
def regression(demos):
    """A briefly regression-trained library: its multi-step error has room to fall."""
    return BehaviourLibrary(max_epochs=60, progress=False).fit(demos)


def _train_sse(lib, demos, behaviour) -> float:
    mine = [d for d in demos if d.behaviour == behaviour]
    x0, v0, tgt, mask, dt = multistep_windows(lib, mine, 3)
    with torch.no_grad():
        pred = torch_predictions(lib.networks_[behaviour], x0, v0, 3, dt, lib.K, lib.D, "midpoint")
    return float((((pred - tgt) ** 2).sum(-1) * mask).sum() / x0.shape[0])


def test_multistep_lowers_the_validation_error_and_keeps_the_split(regression, demos):
    ms = multistep_finetuned(regression, demos, epochs=60, learning_rate=3e-3)
    assert ms.validation_ids() == regression.validation_ids()
    assert ms is not regression and regression.training_report_.get("multistep") is None
    improved = 0
    for b in ms.behaviours_:
        r = ms.training_report_["behaviours"][b]
        assert r["multistep_val_rms_m"] <= r["multistep_val_rms_m_before"]
        improved += r["multistep_val_rms_m"] < 0.99 * r["multistep_val_rms_m_before"]
        assert r["multistep_states"] > 0
    assert improved >= 1
    # the training error (every state of every demonstration) falls on at least one behaviour too
    assert any(_train_sse(ms, demos, b) < _train_sse(regression, demos, b) for b in ms.behaviours_)
    assert ms.training_report_["multistep"]["horizon"] == 3


def test_windows_cover_every_state_with_h_targets(regression, demos):
    d = demos[0]
    x0, v0, tgt, mask, dt = multistep_windows(regression, [d], 3)
    assert x0.shape[0] == tgt.shape[0] == mask.shape[0] and tgt.shape[1:] == (3, 2 if d.x.shape[1] == 2 else 3)
    assert math.isclose(dt, float(np.median(np.diff(d.t))), rel_tol=1e-6)
    # the last start state has one frame to predict, the others all three; consecutive windows shift by a frame
    assert mask[-1].tolist() == [1.0, 0.0, 0.0] and mask[0].tolist() == [1.0, 1.0, 1.0]
    torch.testing.assert_close(tgt[1, 0], x0[2])


@pytest.mark.parametrize("integrator", ["midpoint", "rk4"])
def test_torch_predictions_match_the_recognizer_integrators(regression, integrator):
    b = regression.behaviours_[0]
    net = regression.networks_[b]
    rng = np.random.default_rng(0)
    x0, v0 = rng.normal(0, 0.1, (5, regression.dim_)), rng.normal(0, 0.3, (5, regression.dim_))
    dt = 1 / 30
    with torch.no_grad():
        got = torch_predictions(
            net, torch.as_tensor(x0), torch.as_tensor(v0), 3, dt, regression.K, regression.D, integrator
        )
    stacked = regression.stacked
    idx = regression.behaviours_.index(b)

    def forcing(z):
        full = np.repeat(z, len(regression.behaviours_), axis=0)
        return stacked(full)[idx : idx + 1]

    x, u = x0[None], v0[None]
    for lead in range(3):
        x, u = INTEGRATORS[integrator](forcing, x, u, dt, regression.K, regression.D)
        np.testing.assert_allclose(got[:, lead].numpy(), x[0], atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"integrator": "euler"}, "integrator must be one of"),
        ({"horizon": 0}, "whole numbers >= 1"),
        ({"epochs": 2.5}, "whole numbers >= 1"),
        ({"learning_rate": -1.0}, "learning_rate > 0"),
    ],
)
def test_bad_parameters_are_refused(regression, demos, kwargs, message):
    with pytest.raises(DemonstrationError, match=message):
        multistep_finetuned(regression, demos, **kwargs)


def test_a_behaviour_without_training_demonstrations_is_refused(regression, demos):
    only = [d for d in demos if d.behaviour == regression.behaviours_[0]]
    with pytest.raises(DemonstrationError, match="no training demonstration of behaviour"):
        multistep_finetuned(regression, only, epochs=2)


def test_saved_and_loaded_back(regression, demos, tmp_path):
    ms = multistep_finetuned(regression, demos, epochs=3)
    back = BehaviourLibrary.load(ms.save(tmp_path / "m"))
    assert back.training_report_["multistep"]["epochs"] == 3
    for b in ms.behaviours_:
        for k, v in ms.networks_[b].state_dict().items():
            torch.testing.assert_close(back.networks_[b].state_dict()[k], v)


def test_train_flag_and_module_command(tmp_path, capsys):
    data = tmp_path / "trials"
    write_trials(data, generate_reaching(ReachingParameters(repetitions=3), seed=7))
    out = tmp_path / "lib"
    args = ["--data", str(data), "--out", str(out), "--library-only", "--max-epochs", "30", "--quiet"]
    assert run_cli(train.main, [*args, "--multistep-epochs", "4"]) == 0
    lib = BehaviourLibrary.load(out)
    assert lib.training_report_["multistep"]["epochs"] == 4
    # a negative count is refused before any training
    assert run_cli(train.main, ["--data", str(data), "--out", str(tmp_path / "d"), "--multistep-epochs", "-1"]) == 2
    assert "--multistep-epochs must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
    assert main(["--data", str(data), "--model", str(out), "--out", str(tmp_path / "ms"), "--epochs", "3"]) == 0
    assert "validation rms" in capsys.readouterr().out
    assert BehaviourLibrary.load(tmp_path / "ms").training_report_["multistep"]["epochs"] == 3
    assert main(["--data", str(data), "--model", str(out), "--out", str(tmp_path / "ms")]) == 2
    assert "already exists" in capsys.readouterr().err
