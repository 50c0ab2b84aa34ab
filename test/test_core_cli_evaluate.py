"""evaluate on a lab's own folder: any mode (the recommended one in one command), the rate from the manifest,
the data set named from its manifest; bad options are one-line errors."""

import json
import shutil
from pathlib import Path

import pytest

from dmp_recognition.cli import evaluate
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.trials import TrialSet, write_trials
from dmp_recognition.evaluation.stress import resample_rate

MODEL = Path(__file__).parent / "data" / "model_reaching_ft"


@pytest.fixture(scope="module")
def folder_60hz(reaching_set, tmp_path_factory):
    trials = [resample_rate(t, 60.0) for t in reaching_set.test[::5]]
    ts = TrialSet(
        trials=trials,
        objects=reaching_set.objects,
        behaviours=reaching_set.behaviours,
        rate_hz=60.0,
        description="Our lab's reaching, 60 Hz",
    )
    folder = tmp_path_factory.mktemp("lab") / "reaching60"
    write_trials(folder, ts)
    return folder


def test_recommended_mode_on_own_folder_at_60_hz(folder_60hz, tmp_path, capsys):
    out = tmp_path / "rep"
    code = run_cli(
        evaluate.main,
        ["--model", str(MODEL), "--data", str(folder_60hz), "--mode", "recommended", "--out", str(out), "--quiet"],
    )
    assert code == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    assert report["rate_hz"] == 60.0 and report["mode"] == "reanchored"
    assert "Our lab's reaching, 60 Hz" in report["data"] and "generated" not in report["data"]
    assert report["reaching"]["forced_accuracy"]["1.0"] >= 0.85
    md = (out / "report.md").read_text()
    assert md.startswith("# Evaluation of mode reanchored on Our lab's reaching, 60 Hz")
    assert "at 60 Hz" in capsys.readouterr().out


def test_manifest_rate_is_checked_against_timestamps(folder_60hz, tmp_path, capsys):
    manifest = json.loads((folder_60hz / "manifest.json").read_text())
    manifest["rate_hz"] = 30.0
    bad = tmp_path / "bad"
    shutil.copytree(folder_60hz, bad)
    (bad / "manifest.json").write_text(json.dumps(manifest))
    code = run_cli(evaluate.main, ["--model", str(MODEL), "--data", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "rate_hz 30" in err and "60 Hz" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "options, message",
    [
        (["--mode-params", "{horizon: [3"], "--mode-params is not YAML"),
        (["--mode-params", "3"], "must be a mapping"),
        (["--mode", "reanchored", "--mode-params", "{horizon: 0}"], "horizon must be a positive whole number"),
        (["--mode", "calibrated"], "needs `calibration`"),
    ],
)
def test_bad_mode_options_are_one_line_errors(folder_60hz, tmp_path, capsys, options, message):
    code = run_cli(
        evaluate.main, ["--model", str(MODEL), "--data", str(folder_60hz), "--out", str(tmp_path / "o"), *options]
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
