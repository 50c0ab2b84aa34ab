"""generate and train never overwrite what a user recorded or trained: --force is needed and keeps a backup."""

from __future__ import annotations

import json

import pytest

from dmp_recognition.cli import generate, train
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.trials import read_trials


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("data") / "reaching"
    assert run_cli(generate.main, ["--out", str(folder), "--repetitions", "2"]) == 0
    return folder


def test_generate_over_an_existing_trial_folder_needs_force_and_keeps_a_backup(tmp_path, capsys):
    out = tmp_path / "set"
    assert run_cli(generate.main, ["--out", str(out), "--repetitions", "2", "--seed", "1"]) == 0
    recorded = json.loads((out / "manifest.json").read_text())
    assert run_cli(generate.main, ["--out", str(out), "--repetitions", "1"]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--force" in err and "\n" == err[-1] and err.count("\n") == 1
    assert json.loads((out / "manifest.json").read_text()) == recorded  # untouched
    assert run_cli(generate.main, ["--out", str(out), "--repetitions", "1", "--force"]) == 0
    backups = sorted(tmp_path.glob("set.bak-*"))
    assert len(backups) == 1 and json.loads((backups[0] / "manifest.json").read_text()) == recorded
    assert len(read_trials(backups[0]).trials) == len(recorded["trials"])
    assert len(read_trials(out).trials) == 6
    # an empty folder is not "existing data"
    (tmp_path / "empty").mkdir()
    assert run_cli(generate.main, ["--out", str(tmp_path / "empty"), "--repetitions", "1"]) == 0


@pytest.mark.training
def test_train_never_replaces_a_model_without_force(small_data, tmp_path, capsys):
    out = tmp_path / "model"
    args = ["--data", str(small_data), "--out", str(out), "--max-epochs", "20", "--quiet"]
    assert run_cli(train.main, args) == 0
    first = (out / "weights.pt").read_bytes()
    assert run_cli(train.main, args + ["--train-seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "already exists; nothing was trained" in err
    assert (out / "weights.pt").read_bytes() == first
    assert run_cli(train.main, args + ["--train-seed", "1", "--force"]) == 0
    backups = list(tmp_path.glob("model.bak-*"))
    assert len(backups) == 1 and (backups[0] / "weights.pt").read_bytes() == first
    assert (out / "weights.pt").read_bytes() != first
