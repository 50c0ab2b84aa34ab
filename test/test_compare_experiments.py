"""The comparison as experiments and a report template: a small run of every step, the shipped report rendered
from its JSON, and compare on a lab's own folder (--data --model --mode) in one command."""

import json
from pathlib import Path

import pytest

from dmp_recognition.cli import compare
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.trials import TrialSet, write_trials
from dmp_recognition.evaluation.comparison_report import markdown
from dmp_recognition.evaluation.experiments import DatasetComparison, save_model_files

ROOT = Path(__file__).resolve().parents[1]
MODEL_FT = ROOT / "test" / "data" / "model_reaching_ft"


def test_every_step_on_a_small_test_set(reaching_model, reaching_set, tmp_path):
    sec = DatasetComparison(
        "reaching", {"": reaching_model}, reaching_set.train, reaching_set.test[::20], tmp_path, reaching_set.rate_hz
    ).run(None, leave_out=True)
    save_model_files(sec, tmp_path, "reaching")
    methods = sec["methods"]
    for m in (
        "paper (Upsilon 1.9)",
        "paper",
        "reanchored",
        "calibrated",
        "tempo",
        "reject",
        "1-NN DTW",
        "k-NN Euclidean",
        "Gaussian prefix",
    ):
        assert m in methods, m
    assert sec["best_mode"] in sec["selection"]["modes"] and "tempo" in sec["cost_excluded"]
    assert [r["left_out"] for r in sec["leave_one_out"]] == reaching_model.behaviours_
    assert sec["validation"] == 36 and sec["rate_hz"] == 30.0
    for f in sec["files"].values():
        assert (tmp_path / f).is_file()
    for stem in ("calibration", "reject_calibration", "onset_prior", "rest_check"):
        assert (tmp_path / f"{stem}_reaching.json").is_file()
    report = {"command": "test", "date": "today", "seconds": 1.0, "datasets": {"reaching": sec}}
    md = markdown(json.loads(json.dumps(report, default=float)))
    assert f"Best mode: **{sec['best_mode']}**" in md and "| 1-NN DTW |" in md and "issue" not in md.lower()


def test_shipped_report_is_the_template_over_its_json():
    folder = ROOT / "docs" / "comparison"
    report = json.loads((folder / "report.json").read_text())
    assert markdown(report) == (folder / "report.md").read_text()


@pytest.fixture(scope="module")
def own_folder(reaching_set, tmp_path_factory):
    ts = TrialSet(
        trials=reaching_set.train + reaching_set.test[::10],
        objects=reaching_set.objects,
        behaviours=reaching_set.behaviours,
        rate_hz=30.0,
        description="Lab X reaching",
    )
    folder = tmp_path_factory.mktemp("own") / "lab"
    write_trials(folder, ts)
    return folder


def test_compare_on_own_folder_in_one_command(own_folder, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = run_cli(compare.main, ["--data", str(own_folder), "--model", str(MODEL_FT), "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    own = report["own"]
    assert own["name"].startswith("Lab X reaching") and own["rate_hz"] == 30.0 and own["test"] == 12
    assert set(own["methods"]) == {"recommended (reanchored)", "1-NN DTW", "k-NN Euclidean", "Gaussian prefix"}
    assert own["methods"]["recommended (reanchored)"]["params"]["horizon"] == 3
    md = (out / "report.md").read_text()
    assert "## Lab X reaching" in md and "| recommended (reanchored) |" in md
    assert (out / own["files"]["forced"]).is_file()


def test_own_data_needs_a_model(own_folder, tmp_path, capsys):
    code = run_cli(compare.main, ["--data", str(own_folder), "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and "--data needs --model" in err and err.count("\n") == 1
