"""Deployed model folders: trained from few demonstrations (tiny epochs), read back, refused when corrupt, and run
through the factory, the command lines and the recognizer node's parameter path."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from dmp_recognition.cli import evaluate, train
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.trials import read_trials, write_trials
from dmp_recognition.dmp.library import BehaviourLibrary, demonstrations_from_trials
from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition import deployment as dp
from dmp_recognition.recognition.factory import from_model_folder, make_recognizer
from dmp_recognition.recognition.fusion import FusedRecognizer, PrefixTemplates, PrefixTemplatesError
from dmp_recognition.recognition.recognizer import recognize_trial
from dmp_recognition.ros.params import ParameterError, load_params

pytestmark = pytest.mark.training  # every test here trains networks (or uses a fixture that does)

TINY = ["--max-epochs", "30", "--rollout-epochs", "3", "--multistep-epochs", "3", "--quiet"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A small trial folder: every class 3 times (4 training demonstrations per behaviour, 1 held out)."""
    folder = tmp_path_factory.mktemp("deploy") / "trials"
    ts = generate_reaching(ReachingParameters(repetitions=3), seed=7)
    ts.description = "small reaching set for the deployment tests"
    write_trials(folder, ts)
    return folder


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    """``train --candidates all`` on the small folder: (the deployed folder, the report it printed)."""
    out = tmp_path_factory.mktemp("deploy") / "model"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, "--candidates", "all"])
    assert code == 0, printed.getvalue()
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def folder(trained):
    """A deployed folder chosen among every candidate (``--candidates all``)."""
    return trained[0]


@pytest.fixture(scope="module")
def deployment(folder):
    return dp.Deployment.load(folder)


def corrupt_copy(folder, tmp_path, edit=None):
    """A copy of the deployed folder with ``edit(deployment.json as dict)`` applied (returns the copy)."""
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    if edit is not None:
        path = copy / dp.DEPLOYMENT_FILE
        d = json.loads(path.read_text())
        edit(d)
        path.write_text(json.dumps(d))
    return copy


# ------------------------------------------------------------------------------------------ training
def test_train_writes_one_folder_with_every_part_it_names(folder, deployment, data):
    spec = deployment.spec
    assert spec.data.name == "small reaching set for the deployment tests"
    assert spec.data.rate_hz == pytest.approx(30.0) and spec.data.units == "m"
    assert (folder / "metadata.json").is_file() and (folder / "weights.pt").is_file()
    for name in spec.deployed.files.values():
        assert (folder / name).is_file()
    for name in spec.libraries.values():
        assert (folder / name / "metadata.json").is_file()
    assert spec.libraries["regression"] == "."
    assert deployment.libraries["regression"].rollout_epochs == 0
    if "finetuned" in deployment.libraries:
        assert deployment.libraries["finetuned"].rollout_epochs == 3
    # the validation split is stored by trial id, is the libraries' own, and contains training trials only
    ts = read_trials(data)
    train_ids = {t.trial_id for t in ts.train}
    assert set(spec.validation_ids) <= train_ids
    assert set(spec.validation_ids) == deployment.libraries["regression"].validation_ids()
    assert len(spec.validation_ids) == 3  # one per behaviour
    # every candidate was measured, on validation only
    assert len(spec.report["candidates"]) == len(dp.CANDIDATES) * 3  # on the regression, fine-tuned, multi-step
    assert {"onset_prior", "rest_check"} <= set(spec.report["included"])


def test_stored_operating_point_is_the_validation_optimum_of_the_deployed_configuration(deployment):
    """The threshold maximises the HM averaged over the validation trials and their stress variants, recomputed
    here from the stored split; no candidate scored higher."""
    from dmp_recognition.evaluation.metrics import summarise, sweep
    from dmp_recognition.evaluation.stress import stress_variants

    lib, mode, params = deployment.configuration()
    threshold = params.pop("threshold")
    assert threshold == deployment.spec.deployed.threshold
    train_trials = generate_reaching(ReachingParameters(repetitions=3), seed=7).train
    val = [t for t in train_trials if t.trial_id in set(deployment.spec.validation_ids)]
    if "templates" in params:  # validation is scored against the gradient-training demonstrations only
        fit = [t for t in train_trials if t.trial_id not in set(deployment.spec.validation_ids)]
        params["templates"] = PrefixTemplates.fit(fit, lib.behaviours_, 30.0, lib.speed_threshold)
    rec = make_recognizer(lib, mode, rate_hz=30.0, threshold=math.inf, **params)
    sets = [cmp.mode_records(rec, val)] + [
        cmp.mode_records(rec, trials, onset_delay=delay) for trials, delay in stress_variants(val).values()
    ]
    mean = np.mean(
        [[r["hm"] if math.isfinite(r["hm"]) else 0.0 for r in sweep(rs, cmp.THRESHOLDS)] for rs in sets], axis=0
    )
    assert cmp.THRESHOLDS[int(np.argmax(mean))] == pytest.approx(threshold)
    stored = deployment.spec.validation
    assert stored["hm_stressed_mean"] == pytest.approx(mean.max())
    assert stored["hm"] == pytest.approx(summarise(sets[0], threshold)["hm"])
    top = max(c["validation"]["hm_stressed_mean"] for c in deployment.spec.report["candidates"])
    assert stored["hm_stressed_mean"] >= top - 1e-9  # no candidate was better on validation


def test_report_is_printed(trained):
    out, text = trained
    assert "deployed: " in text and "validation A " in text and " HM " in text
    assert "onset prior: " in text and "rest check: " in text and "paper mode" in text
    for name, _, _ in dp.CANDIDATES:  # every candidate's validation score, on every library
        for role in ("regression", "finetuned", "multistep"):
            assert f"candidate {name} on the {role} library: validation HM " in text
    assert str(out) in text


def test_existing_folder_is_never_replaced_without_force(data, folder, tmp_path, capsys):
    out = corrupt_copy(folder, tmp_path)
    before = (out / dp.DEPLOYMENT_FILE).read_bytes()
    assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, "--train-seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "already exists; nothing was trained" in err and err.count("\n") == 1
    assert (out / dp.DEPLOYMENT_FILE).read_bytes() == before
    assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, "--train-seed", "1", "--force"]) == 0
    backups = list(tmp_path.glob("copy.bak-*"))
    assert len(backups) == 1 and (backups[0] / dp.DEPLOYMENT_FILE).read_bytes() == before
    dp.Deployment.load(out)  # the new one is complete
    assert not list(tmp_path.glob(".copy.*"))  # no temporary folder left


def test_too_few_demonstrations_for_a_validation_split_train_the_library_alone(tmp_path, capsys):
    small = tmp_path / "small"
    write_trials(small, generate_reaching(ReachingParameters(repetitions=2), seed=3))
    out = tmp_path / "m"
    assert run_cli(train.main, ["--data", str(small), "--out", str(out), *TINY]) == 0
    assert "too few demonstrations" in capsys.readouterr().out
    assert not dp.is_deployment(out)
    BehaviourLibrary.load(out)


def test_finetuned_copy_equals_fitting_with_rollout_epochs():
    trials = generate_reaching(ReachingParameters(repetitions=3), seed=5).train
    demos = demonstrations_from_trials(trials)
    direct = BehaviourLibrary(max_epochs=20, rollout_epochs=3, progress=False).fit(demos)
    reg = BehaviourLibrary(max_epochs=20, progress=False).fit(demos)
    ft = reg.finetuned(demos, rollout_epochs=3)
    assert ft.validation_ids() == direct.validation_ids() == reg.validation_ids()
    for b in direct.behaviours_:
        for k, v in direct.networks_[b].state_dict().items():
            torch.testing.assert_close(ft.networks_[b].state_dict()[k], v, atol=1e-6, rtol=1e-5)
    # the regression library itself is untouched
    reg_again = BehaviourLibrary(max_epochs=20, progress=False).fit(demos)
    for b in reg.behaviours_:
        for k, v in reg_again.networks_[b].state_dict().items():
            torch.testing.assert_close(reg.networks_[b].state_dict()[k], v)
    with pytest.raises(ValueError, match="already trajectory fine-tuned"):
        ft.finetuned(demos)


# ------------------------------------------------------------------------------------------ corrupt folders
@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["deployed"].update(threshold="high"), r"deployed\.threshold: "),
        (lambda d: d["deployed"].update(threshold=0.5), r"deployed\.threshold: "),
        (lambda d: d["deployed"].update(mode="fast"), r"deployed\.mode: 'fast' is not a recognizer mode"),
        (lambda d: d["deployed"].update(library="other"), r"deployed\.library: "),
        (lambda d: d["deployed"]["params"].update(horizon=-2), r"deployed: "),
        (lambda d: d["deployed"]["params"].update(speed=2), r"deployed: .*no parameter"),
        (lambda d: d.update(validation_ids=["nope"]), r"validation_ids do not match"),
        (lambda d: d.update(validation_ids="all"), r"validation_ids: "),
        (lambda d: d.update(extra=1), r"extra: unknown key"),
        (lambda d: d.pop("deployed"), r"deployed: missing required key"),
        (lambda d: d["data"].update(rate_hz=float("nan")), r"data\.rate_hz: "),
        (lambda d: d["libraries"].update(regression="../x"), r"libraries\.regression: '\.\./x' must be a name inside"),
        (lambda d: d.update(version=99), r"version 99 is not supported"),
    ],
)
def test_corrupt_deployment_json_is_one_clear_error(folder, tmp_path, edit, message):
    copy = corrupt_copy(folder, tmp_path, edit)
    with pytest.raises(dp.DeploymentError, match=message) as info:
        dp.Deployment.load(copy)
    assert "\n" not in str(info.value)


def test_bad_json_and_missing_parts_are_refused(folder, deployment, tmp_path):
    copy = corrupt_copy(folder, tmp_path)
    (copy / dp.DEPLOYMENT_FILE).write_text('{"format": "dmp_recognition.deployment", ')
    with pytest.raises(dp.DeploymentError, match="not valid JSON"):
        dp.Deployment.load(copy)
    shutil.rmtree(copy)
    parts = [*deployment.spec.deployed.files.values(), *[n for r, n in deployment.spec.libraries.items() if n != "."]]
    for name in parts:
        copy = corrupt_copy(folder, tmp_path)
        target = copy / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()
        with pytest.raises(dp.DeploymentError, match=f"'{name}' is missing from the folder"):
            dp.Deployment.load(copy)
        shutil.rmtree(copy)
    copy = corrupt_copy(folder, tmp_path)
    (copy / "weights.pt").write_bytes(b"not weights")
    with pytest.raises(dp.ModelFormatError, match="corrupt or truncated"):
        dp.Deployment.load(copy)
    with pytest.raises(dp.DeploymentError, match="nothing does not exist"):
        dp.Deployment.load(tmp_path / "nothing")
    BehaviourLibrary.load(folder).save(tmp_path / "library")
    with pytest.raises(dp.DeploymentError, match="not a deployed model folder"):
        dp.Deployment.load(tmp_path / "library")


def test_a_corrupt_part_file_is_refused(folder, deployment, tmp_path):
    if not deployment.spec.deployed.files:
        pytest.skip("the deployed configuration uses no model file on this data")
    name = next(iter(deployment.spec.deployed.files.values()))
    copy = corrupt_copy(folder, tmp_path)
    (copy / name).write_text('{"format": "something else", "version": 1}')
    with pytest.raises(dp.DeploymentError, match=name):
        dp.Deployment.load(copy)


# ------------------------------------------------------------------------------------------ factory
def test_factory_builds_the_deployed_configuration_and_paper_mode_one_parameter_away(deployment, folder):
    trial = generate_reaching(ReachingParameters(repetitions=3), seed=7).test[0]
    rec = from_model_folder(folder, rate_hz=30.0)
    assert rec.threshold == pytest.approx(deployment.spec.deployed.threshold)
    lib, mode, params = deployment.configuration()
    direct = make_recognizer(lib, mode, rate_hz=30.0, **params)
    a, b = recognize_trial(rec, trial), recognize_trial(direct, trial)
    np.testing.assert_allclose(a.errors, b.errors)
    assert type(rec).__name__ == ("OnlineRecognizer" if mode == "paper" else "ExtendedRecognizer")
    paper = from_model_folder(deployment, rate_hz=30.0, mode="paper")
    assert type(paper).__name__ == "OnlineRecognizer" and paper.threshold == 1.9
    assert paper.library is deployment.libraries["regression"]
    ref = make_recognizer(deployment.libraries["regression"], "paper", rate_hz=30.0)
    np.testing.assert_allclose(recognize_trial(paper, trial).errors, recognize_trial(ref, trial).errors)
    assert from_model_folder(deployment, rate_hz=30.0, threshold=1.5).threshold == 1.5
    with pytest.raises(dp.DeploymentError, match="does not exist"):
        from_model_folder(folder.parent / "nothing")


# ------------------------------------------------------------------------------------------ node parameters
def test_node_runs_the_folders_configuration_when_mode_is_unset(folder, deployment):
    from dmp_recognition.ros.recognizer_node import build_pipeline

    conf = deployment.node_parameters()
    p = load_params({"model_path": str(folder)})
    assert p.mode == deployment.spec.deployed.mode and p.upsilon == pytest.approx(deployment.spec.deployed.threshold)
    assert p.mode_params == conf["mode_params"]
    assert p.model_folder == deployment.library_folder().resolve()
    pipe = build_pipeline(p)
    assert pipe.threshold == p.upsilon
    assert pipe.library.rollout_epochs == lib_rollout(deployment)
    trial = generate_reaching(ReachingParameters(repetitions=3), seed=7).test[1]
    lib, mode, params = deployment.configuration()
    got = recognize_trial(pipe.runner.recognizer, trial).errors
    np.testing.assert_allclose(got, recognize_trial(make_recognizer(lib, mode, rate_hz=30.0, **params), trial).errors)
    # ~upsilon and ~mode_params given override the threshold and parameters
    p2 = load_params({"model_path": str(folder), "upsilon": 3.5})
    assert p2.mode == p.mode and p2.upsilon == 3.5


def test_node_paper_mode_is_one_parameter_away(folder):
    p = load_params({"model_path": str(folder), "mode": "paper"})
    assert p.mode == "paper" and p.upsilon == 1.9 and p.mode_params == {}
    assert p.model_folder == folder.resolve()
    with pytest.raises(ParameterError, match=r"^~mode_params: .*mode 'paper' takes none"):
        load_params({"model_path": str(folder), "mode": "paper", "mode_params": {"horizon": 3}})


def test_node_refuses_a_corrupt_deployed_folder_in_one_line(folder, tmp_path):
    copy = corrupt_copy(folder, tmp_path, lambda d: d["deployed"].update(threshold="x"))
    with pytest.raises(ParameterError, match=r"^~model_path: .*deployed\.threshold") as info:
        load_params({"model_path": str(copy)})
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------------------------ command lines
def test_evaluate_runs_the_deployed_configuration_by_default(folder, deployment, data, tmp_path, capsys):
    out = tmp_path / "eval"
    assert run_cli(evaluate.main, ["--model", str(folder), "--data", str(data), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["mode"] == deployment.spec.deployed.mode
    assert report["reaching"]["summary"]["threshold"] == pytest.approx(deployment.spec.deployed.threshold)
    assert report["data"].startswith("small reaching set for the deployment tests")
    assert "(deployed)" in report["title"]
    out2 = tmp_path / "eval_paper"
    assert run_cli(evaluate.main, ["--model", str(folder), "--mode", "paper", "--out", str(out2), "--quiet"]) == 0
    report2 = json.loads((out2 / "report.json").read_text())
    assert report2["mode"] == "paper" and report2["reaching"]["summary"]["threshold"] == 1.9
    assert report2["data"].startswith("small reaching set")  # the folder's own data, named from its manifest
    capsys.readouterr()
    lib_only = tmp_path / "lib"
    BehaviourLibrary.load(folder).save(lib_only)
    assert (
        run_cli(
            evaluate.main,
            ["--model", str(lib_only), "--data", str(data), "--mode", "deployed", "--out", str(tmp_path / "e3")],
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "--mode deployed needs a deployed model folder" in err and err.count("\n") == 1


def lib_rollout(deployment) -> int:
    """Fine-tuning epochs of the deployed configuration's library."""
    return deployment.libraries[deployment.spec.deployed.library].rollout_epochs


def test_demo_runs_the_shipped_deployment_by_default(folder, deployment, monkeypatch):
    import dmp_recognition.ros.demo as ros_demo
    from dmp_recognition.cli import demo

    calls = []
    monkeypatch.setattr(ros_demo, "run_demo", lambda **kw: calls.append(kw) or 0)
    monkeypatch.setattr(demo, "DEPLOYED", str(folder))
    assert demo.main([]) == 0
    conf = deployment.node_parameters()
    assert Path(calls[-1]["model"]).resolve() == Path(conf["model_path"]).resolve()
    assert calls[-1]["mode"] == conf["mode"]
    assert calls[-1]["upsilon"] == conf["upsilon"] and json.loads(calls[-1]["mode_params"]) == conf["mode_params"]
    assert demo.main(["--mode", "paper"]) == 0  # one parameter away
    assert calls[-1]["mode"] == "paper" and calls[-1]["upsilon"] == 1.9
    assert calls[-1]["model"].endswith("test/data/model_reaching")  # paper mode's shipped library
    monkeypatch.setattr(demo, "DEPLOYED", str(folder.parent / "none"))
    assert demo.main([]) == 0  # no deployment shipped: paper mode as before
    assert calls[-1]["mode"] == "paper" and calls[-1]["upsilon"] == 1.9
    assert calls[-1]["model"].endswith("test/data/model_reaching")


def test_compare_measures_the_deployed_configuration_against_the_baselines(folder, deployment, tmp_path):
    from dmp_recognition.cli import compare

    out = tmp_path / "cmp"
    assert (
        run_cli(
            compare.main,
            ["--model", str(folder), "--mode", "deployed", "--mode", "paper", "--out", str(out), "--quiet"],
        )
        == 0
    )
    own = json.loads((out / "report.json").read_text())["own"]
    assert own["name"].startswith("small reaching set for the deployment tests")  # its data, from the manifest
    name = f"deployed ({deployment.spec.deployed.mode})"
    assert own["methods"][name]["threshold"] == pytest.approx(deployment.spec.deployed.threshold)
    assert own["validation"] == len(deployment.spec.validation_ids)
    assert {"paper", "1-NN DTW"} <= set(own["methods"])


# ------------------------------------------------------------------------------------------ fused folders
FUSED = next(c for c in dp.CANDIDATES if c[1] == "fused")


@pytest.fixture(scope="module")
def fused_folder(data, tmp_path_factory):
    """A deployed folder whose configuration is the fused candidate (the only one offered to the selection)."""
    out = tmp_path_factory.mktemp("deploy") / "fused"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dp, "CANDIDATES", (FUSED,))
        assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY]) == 0
    return out


def test_fused_is_a_candidate_on_every_library(deployment):
    names = [(c["name"], c["library"]) for c in deployment.spec.report["candidates"]]
    assert {(FUSED[0], r) for r in ("regression", "finetuned", "multistep")} <= set(names)
    for c in deployment.spec.report["candidates"]:
        if c["mode"] == "fused":
            assert c["prefix_weight"]["weight"] > 0 and c["prefix_weight"]["trials"] == 3


def test_fused_folder_round_trips_with_its_templates(fused_folder, data):
    dep = dp.Deployment.load(fused_folder)
    d = dep.spec.deployed
    assert d.mode == "fused" and d.files["templates"] == "prefix_templates.json"
    assert (fused_folder / "prefix_templates.json").is_file()
    tpl = dep.parts["templates"]
    assert isinstance(tpl, PrefixTemplates) and tpl.rate_hz == pytest.approx(30.0)
    train_trials = read_trials(data).train
    assert sum(len(v) for v in tpl.motions.values()) == len(train_trials)  # deployed: every training trial
    # the weight is the likelihood weight measured on validation, stored as a parameter of the configuration
    entry = next(c for c in dep.spec.report["candidates"] if c["library"] == d.library)
    assert (
        d.params["prefix_weight"] == pytest.approx(entry["prefix_weight"]["weight"]) and d.params["prefix_weight"] > 0
    )
    assert d.params["horizon"] == 3 and d.params["tempo_pooling"] == "shared"
    # the onset prior and the rest check were tried on the fused configuration (not skipped as for paper mode)
    assert "weights" in dep.spec.report["included"]["onset_prior"]
    assert "mean_caught" in dep.spec.report["included"]["rest_check"]
    assert "templates" in dep.describe()


def test_fused_validation_never_meets_its_own_trials(fused_folder, data):
    """Re-scoring the validation trials against templates of the gradient-training demonstrations reproduces the
    stored likelihood weight; the deployed templates (which hold the validation trials) would leave no prefix
    evidence to measure."""
    from dmp_recognition.recognition.fusion import fused_validation

    dep = dp.Deployment.load(fused_folder)
    lib = dep.libraries[dep.spec.deployed.library]
    ids = set(dep.spec.validation_ids)
    train_trials = read_trials(data).train
    fit = [t for t in train_trials if t.trial_id not in ids]
    val = [t for t in train_trials if t.trial_id in ids]
    dyn = {k: v for k, v in dp._plain_params(FUSED[2]).items()}
    got = fused_validation(lib, fit, [(val, 0)], 30.0, dyn, lib.speed_threshold)
    assert got["weight"]["weight"] == pytest.approx(dep.spec.deployed.params["prefix_weight"], rel=1e-9)
    assert got["weight"]["prefix_variance_m2"] > 0
    # against templates that hold them, the validation trials find themselves: no prefix evidence is left
    with pytest.raises(PrefixTemplatesError, match="no generative or prefix score"):
        fused_validation(lib, train_trials, [(val, 0)], 30.0, dyn, lib.speed_threshold)


def test_factory_and_node_build_the_fused_recognizer_from_its_parts(fused_folder):
    from dmp_recognition.recognition.recognizer import recognize_trial as run
    from dmp_recognition.ros.recognizer_node import build_pipeline

    dep = dp.Deployment.load(fused_folder)
    d = dep.spec.deployed
    rec = from_model_folder(fused_folder, rate_hz=30.0)
    assert isinstance(rec, FusedRecognizer) and rec.prefix_weight == pytest.approx(d.params["prefix_weight"])
    # by hand: the library folder, the templates file and the parameters of deployment.json
    lib = BehaviourLibrary.load(dep.library_folder())
    parts = {k: dp._load_part(k, fused_folder / name) for k, name in d.files.items()}
    assert isinstance(parts["templates"], PrefixTemplates)
    hand = make_recognizer(lib, "fused", rate_hz=30.0, threshold=d.threshold, **dp._plain_params(d.params), **parts)
    node = load_params({"model_path": str(fused_folder)})
    tpl_path = str((fused_folder / "prefix_templates.json").resolve())
    assert dep.node_parameters()["mode_params"]["templates"] == tpl_path
    assert node.mode == "fused" and node.mode_params["templates"] == tpl_path
    pipe = build_pipeline(node)
    assert isinstance(pipe.runner.recognizer, FusedRecognizer)
    decided = 0
    for trial in generate_reaching(ReachingParameters(repetitions=3), seed=7).test[:6]:
        a, b, c = run(rec, trial), run(hand, trial), run(pipe.runner.recognizer, trial)
        assert decision_of(a) == decision_of(b) == decision_of(c)
        np.testing.assert_allclose(a.errors, b.errors)
        np.testing.assert_allclose(c.errors, b.errors)
        decided += a.decision is not None
    assert decided > 0  # the comparison covers decisions, not only undecided trials


def test_fused_folder_has_its_during_motion_reject_one_parameter_away(fused_folder, data, tmp_path, monkeypatch):
    """A fused deployment also holds the reject statistic of mode fused_reject, calibrated on its validation
    records: the same configuration plus the curve and the hold, built by the factory and the node with
    ``mode="fused_reject"``; the curve file is checked on load."""
    from dmp_recognition.recognition import cumulative_reject as cr
    from dmp_recognition.recognition.fusion import fused_validation
    from dmp_recognition.ros.recognizer_node import build_pipeline

    dep = dp.Deployment.load(fused_folder)
    d, rj = dep.spec.deployed, dep.spec.reject
    assert rj is not None and rj.mode == "fused_reject" and rj.library == d.library and rj.threshold == d.threshold
    assert rj.files == {**d.files, "reject_curve": "reject_curve.json"}
    rest = dict(rj.params)
    hold = rest.pop("hold_threshold")
    assert rest == d.params
    curve = dep.parts["reject_curve"]
    assert isinstance(curve, cr.RejectCurve) and 0 < hold < curve.reject_threshold
    report = dep.spec.report["reject"]
    assert report["available"] and report["hold_threshold"] == hold
    assert report["reject_threshold"] == pytest.approx(curve.reject_threshold)
    # the curve is the one of the validation records the configuration was chosen on
    lib = dep.libraries[d.library]
    ids = set(dep.spec.validation_ids)
    train_trials = read_trials(data).train
    fit = [t for t in train_trials if t.trial_id not in ids]
    val = [t for t in train_trials if t.trial_id in ids]
    params = {**dp._plain_params(d.params), **{k: dep.parts[k] for k in d.files if k != "templates"}}
    params.pop("prefix_weight")
    fv = fused_validation(lib, fit, [(val, 0)], 30.0, params, lib.speed_threshold)
    again = cr.fit_curve(fv["records"][0], fv["weight"]["residual_mean_m"], 30.0)
    np.testing.assert_allclose(again.values, curve.values, rtol=1e-6)  # a library read back: float32 weights
    # factory and node
    rec = from_model_folder(fused_folder, rate_hz=30.0, mode="fused_reject")
    assert isinstance(rec, cr.FusedRejectRecognizer) and rec.hold_threshold == pytest.approx(hold)
    assert rec.cum_reject_threshold == pytest.approx(curve.reject_threshold) and rec.threshold == d.threshold
    node = load_params({"model_path": str(fused_folder), "mode": "fused_reject"})
    assert node.mode == "fused_reject" and node.upsilon == pytest.approx(d.threshold)
    assert node.mode_params["reject_curve"] == str((fused_folder / "reject_curve.json").resolve())
    assert node.mode_params["hold_threshold"] == pytest.approx(hold)
    pipe = build_pipeline(node)
    assert isinstance(pipe.runner.recognizer, cr.FusedRejectRecognizer)
    trial = generate_reaching(ReachingParameters(repetitions=3), seed=7).test[2]
    np.testing.assert_allclose(
        recognize_trial(pipe.runner.recognizer, trial).errors, recognize_trial(rec, trial).errors
    )
    # the command lines: evaluate / compare and the demo take the same configuration
    import dmp_recognition.ros.demo as ros_demo
    from dmp_recognition.cli import demo

    lib_e, mode_e, params_e, _ = evaluate.model_configuration(str(fused_folder), "fused_reject")
    assert mode_e == "fused_reject" and params_e["threshold"] == d.threshold
    assert params_e["hold_threshold"] == hold and params_e["reject_curve"].endswith("reject_curve.json")
    calls = []
    monkeypatch.setattr(ros_demo, "run_demo", lambda **kw: calls.append(kw) or 0)
    monkeypatch.setattr(demo, "DEPLOYED", str(fused_folder))
    assert demo.main(["--mode", "fused_reject"]) == 0
    assert calls[-1]["mode"] == "fused_reject" and calls[-1]["upsilon"] == d.threshold
    assert json.loads(calls[-1]["mode_params"]) == dep.node_parameters("reject")["mode_params"]
    # offline evaluation applies the mode's reject option and hold (as the recognizer does online)
    rec_off = cmp.mode_records(rec, [trial])[0]
    assert (rec_off.reject_threshold, rec_off.hold_threshold) == (rec.cum_reject_threshold, rec.hold_threshold)
    # a damaged curve is one clear error; a folder without the reject configuration still loads
    copy = corrupt_copy(fused_folder, tmp_path)
    (copy / "reject_curve.json").write_text('{"format": "dmp_recognition.reject_curve", "version": 1}')
    with pytest.raises(dp.DeploymentError, match=r"reject_curve\.json: .*missing or invalid field") as info:
        dp.Deployment.load(copy)
    assert "\n" not in str(info.value)
    old = corrupt_copy(fused_folder, tmp_path / "old", lambda spec: spec.pop("reject"))
    (old / "reject_curve.json").unlink()
    assert dp.Deployment.load(old).which("fused_reject") is None


def decision_of(result) -> tuple | None:
    """(behaviour, object, frame) of a recognition result's decision, None when undecided."""
    d = result.decision
    return None if d is None else (d.behaviour, d.object, d.frame)


@pytest.mark.parametrize(
    "damage, message",
    [
        ("missing", r"'prefix_templates\.json' is missing from the folder"),
        ("garbage", r"prefix_templates\.json: .*"),
        ("truncated", r"prefix_templates\.json: .*"),
        ("behaviour", r"deployed: .*"),
        ("rate", r"templates: fitted at 60 Hz but data\.rate_hz is 30 Hz"),
        ("nan", r"prefix_templates\.json: "),
    ],
)
def test_missing_corrupt_or_mismatched_templates_are_one_clear_error(fused_folder, tmp_path, damage, message):
    copy = corrupt_copy(fused_folder, tmp_path)
    path = copy / "prefix_templates.json"
    d = json.loads(path.read_text())
    if damage == "missing":
        path.unlink()
    elif damage == "garbage":
        path.write_text('{"format": "something else", "version": 1}')
    elif damage == "truncated":
        path.write_text(path.read_text()[:200])
    elif damage == "behaviour":  # templates of another library: one behaviour missing
        gone = d["behaviours"].pop()
        d["motions_m"].pop(gone)
        path.write_text(json.dumps(d))
    elif damage == "rate":
        d["rate_hz"] = 60.0
        path.write_text(json.dumps(d))
    else:
        d["motions_m"][d["behaviours"][0]][0][0][0] = float("nan")
        path.write_text(json.dumps(d))
    with pytest.raises(dp.DeploymentError, match=message) as info:
        dp.Deployment.load(copy)
    assert "\n" not in str(info.value)
    with pytest.raises(ParameterError, match=r"^~model_path: "):  # the node says the same in one line
        load_params({"model_path": str(copy)})


def test_compare_scores_the_fused_validation_against_gradient_training_templates(fused_folder, tmp_path):
    """compare's validation figures of a deployed fused folder are the ones train chose with (the deployed
    templates hold the validation trials: scored against them each would find itself)."""
    from dmp_recognition.cli import compare

    out = tmp_path / "cmp"
    assert (
        run_cli(compare.main, ["--model", str(fused_folder), "--mode", "deployed", "--out", str(out), "--quiet"]) == 0
    )
    got = json.loads((out / "report.json").read_text())["own"]["methods"]["deployed (fused)"]["validation"]
    stored = dp.Deployment.load(fused_folder).spec.validation
    assert got["threshold"] == pytest.approx(stored["threshold"])
    assert got["accuracy"] == pytest.approx(stored["accuracy"]) and got["hm"] == pytest.approx(stored["hm"])


def test_the_shipped_deployed_folder_runs_fused_with_every_training_trial_as_template():
    from dmp_recognition import paths
    from dmp_recognition.cli import demo

    dep = dp.Deployment.load(paths.share_path(demo.DEPLOYED))
    d = dep.spec.deployed
    assert d.mode == "fused" and d.library in ("finetuned", "multistep") and set(d.files) <= {"templates", "rest_check"}
    assert "templates" in d.files
    assert d.params["prefix_weight"] > 0 and dep.spec.validation["candidate"] == FUSED[0]
    tpl = dep.parts["templates"]
    assert sum(len(v) for v in tpl.motions.values()) == dep.spec.data.train_trials == 180
    assert dep.node_parameters()["mode_params"]["templates"].endswith("prefix_templates.json")
    assert dep.which("fused_reject") == "reject" and dep.node_parameters("reject")["mode"] == "fused_reject"
    assert dep.node_parameters("reject")["mode_params"]["reject_curve"].endswith("reject_curve.json")
    best = max(dep.spec.report["candidates"], key=lambda c: c["validation"]["hm_stressed_mean"])
    assert best["name"] == FUSED[0] and best["library"] == d.library


def test_default_selection_deploys_fused_on_the_better_fine_tuned_library(data, tmp_path):
    """By default train scores only the default configuration (fused) on the fine-tuned and the multi-step library
    (without either, the regression one) and deploys the better on validation, with the weight and threshold
    chosen there."""
    out = tmp_path / "default"
    assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY]) == 0
    dep = dp.Deployment.load(out)
    runs = dep.spec.report["candidates"]
    assert [(c["name"], c["library"]) for c in runs] == [
        (dp.DEFAULT_CANDIDATE, "finetuned"),
        (dp.DEFAULT_CANDIDATE, "multistep"),
    ]
    best = max(runs, key=lambda c: c["validation"]["hm_stressed_mean"])
    assert dep.spec.deployed.mode == "fused" and dep.spec.deployed.library == best["library"]
    assert dep.spec.deployed.threshold == pytest.approx(best["validation"]["threshold"])
    assert set(dep.spec.libraries) == {"regression", best["library"]}
    plain = tmp_path / "plain"
    args = ["--data", str(data), "--out", str(plain), "--max-epochs", "30", "--rollout-epochs", "0"]
    assert run_cli(train.main, [*args, "--multistep-epochs", "0", "--quiet"]) == 0
    d = dp.Deployment.load(plain).spec
    assert d.deployed.mode == "fused" and d.deployed.library == "regression" and "finetuned" not in d.libraries


# ------------------------------------------------------------------------------------------ libraries trained elsewhere
def _train_demos(data):
    return demonstrations_from_trials(read_trials(data).split("train"))


def _weights(lib):
    return {b: [p.detach().clone() for p in lib.networks_[b].parameters()] for b in lib.behaviours_}


def _same(a, b) -> bool:
    return all(torch.equal(x, y) for k in a for x, y in zip(a[k], b[k]))


def test_init_seed_changes_the_networks_and_keeps_the_validation_split(data, tmp_path):
    demos = _train_demos(data)
    base = BehaviourLibrary(max_epochs=20, seed=0, progress=False).fit(demos)
    other = BehaviourLibrary(max_epochs=20, seed=0, init_seed=5, progress=False).fit(demos)
    again = BehaviourLibrary(max_epochs=20, seed=0, init_seed=0, progress=False).fit(demos)
    assert other.validation_ids() == base.validation_ids()
    assert not _same(_weights(other), _weights(base))
    assert _same(_weights(again), _weights(base))  # init_seed = seed is the default's initialisation
    assert BehaviourLibrary(max_epochs=20, seed=1, progress=False).fit(demos).validation_ids() != base.validation_ids()
    assert BehaviourLibrary.load(other.save(tmp_path / "other")).init_seed == 5
    assert BehaviourLibrary.load(base.save(tmp_path / "base")).init_seed is None
    assert "init_seed" not in json.loads((tmp_path / "base" / "metadata.json").read_text())["hyperparameters"]


def test_train_refuses_a_negative_seed_in_one_line(data, tmp_path, capsys):
    for opt in ("--train-seed", "--init-seed"):
        out = tmp_path / opt.strip("-")
        assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, opt, "-1"]) == 2
        err = capsys.readouterr().err
        assert f"{opt} must be >= 0, got -1" in err and err.count("\n") == 1
        assert not out.exists()


def test_deploy_libraries_chooses_as_train_does_on_the_same_libraries(data, tmp_path):
    """The selection of ``train`` run on libraries trained elsewhere: offered the library ``train`` chose (and
    the regression one), it writes the same configuration at the same operating point."""
    out = tmp_path / "trained"
    assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, "--init-seed", "3"]) == 0
    dep = dp.Deployment.load(out)
    role = dep.spec.deployed.library
    libs = {r: BehaviourLibrary.load(out / dp.LIBRARY_FOLDERS[r]) for r in {"regression", role}}
    ts = read_trials(data)
    again = dp.deploy_libraries(
        libs, ts.split("train"), tmp_path / "again", data_name="again", rate_hz=ts.rate_hz, log=lambda s: None
    )
    a, b = dep.spec, again.spec
    assert (b.deployed.library, b.deployed.mode) == (role, a.deployed.mode)
    assert b.deployed.threshold == a.deployed.threshold and b.deployed.params == a.deployed.params
    assert b.validation == a.validation and b.validation_ids == a.validation_ids and b.data.name == "again"
    trial = ts.split("test")[0]
    r1, r2 = (recognize_trial(from_model_folder(f), trial) for f in (out, tmp_path / "again"))
    np.testing.assert_array_equal(r1.errors, r2.errors)
    assert r1.decision is not None and r2.decision is not None
    assert (r1.decision.hypothesis, r1.decision.frame) == (r2.decision.hypothesis, r2.decision.frame)


def test_deploy_libraries_refuses_libraries_it_cannot_deploy(data, tmp_path):
    demos, ts = _train_demos(data), read_trials(data)
    reg = BehaviourLibrary(max_epochs=20, seed=0, progress=False).fit(demos)
    other_split = BehaviourLibrary(max_epochs=20, seed=1, progress=False).fit(demos)
    with pytest.raises(dp.DeploymentError, match="different validation splits"):
        dp.deploy_libraries({"regression": reg, "multistep": other_split}, ts.split("train"), tmp_path / "a")
    with pytest.raises(dp.DeploymentError, match="a regression library"):
        dp.deploy_libraries({"multistep": reg}, ts.split("train"), tmp_path / "b")
    with pytest.raises(dp.DeploymentError, match="a regression library"):
        dp.deploy_libraries({"regression": reg, "ensemble": reg}, ts.split("train"), tmp_path / "c")
    assert not any((tmp_path / n).exists() for n in "abc")


def test_train_ensemble_is_the_mean_of_members_trained_from_consecutive_initialisations(data, tmp_path, capsys):
    from dmp_recognition.dmp.multistep import multistep_finetuned

    out = tmp_path / "ensemble"
    assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, "--ensemble", "2"]) == 0
    assert "the mean of 2 members, initialisations [0, 1]" in capsys.readouterr().out
    dep = dp.Deployment.load(out)
    role = dep.spec.deployed.library
    assert role in ("finetuned", "multistep") and dep.spec.report["ensemble"] == {"members": 2, "init_seeds": [0, 1]}
    lib = BehaviourLibrary.load(out / dp.LIBRARY_FOLDERS[role])
    assert lib.hidden == (64, 64)
    demos = _train_demos(data)
    threads = torch.get_num_threads()
    torch.set_num_threads(dp.TRAIN_THREADS)
    try:
        members = []
        for init in (0, 1):
            reg = BehaviourLibrary(max_epochs=30, seed=0, init_seed=init, progress=False).fit(demos)
            ft = reg.finetuned(demos, rollout_epochs=3)
            members.append((reg, ft if role == "finetuned" else multistep_finetuned(ft, demos, epochs=3)))
    finally:
        torch.set_num_threads(threads)
    z = torch.randn(100, 6, dtype=torch.float64) * 0.3
    with torch.no_grad():
        for b in lib.behaviours_:
            mean = (members[0][1].networks_[b](z) + members[1][1].networks_[b](z)) / 2
            assert float((lib.networks_[b](z) - mean).abs().max()) < 1e-9
    assert _same(_weights(BehaviourLibrary.load(out)), _weights(members[0][0]))  # paper mode: the first member
    result = recognize_trial(from_model_folder(out), read_trials(data).split("test")[0])
    assert result.decision is not None


def test_train_refuses_an_ensemble_it_cannot_build_in_one_line(data, tmp_path, capsys):
    for args, message in (
        (["--ensemble", "0"], "--ensemble must be >= 1, got 0"),
        (["--ensemble", "2", "--library-only"], "--ensemble applies to the deployed folder"),
    ):
        out = tmp_path / "m"
        assert run_cli(train.main, ["--data", str(data), "--out", str(out), *TINY, *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and not out.exists()


def test_an_ensemble_without_a_validation_split_says_it_is_not_applied(tmp_path, capsys):
    small = tmp_path / "small"
    write_trials(small, generate_reaching(ReachingParameters(repetitions=2), seed=3))
    out = tmp_path / "m"
    assert run_cli(train.main, ["--data", str(small), "--out", str(out), *TINY, "--ensemble", "3"]) == 0
    printed = capsys.readouterr().out
    assert "too few demonstrations" in printed and "--ensemble needs the validation split and is not applied" in printed
    assert not dp.is_deployment(out) and BehaviourLibrary.load(out).hidden == (32, 32)
