"""Behaviour library files: round trip, and corrupt / truncated / incompatible / malicious files."""

import json
import pickle
import shutil

import numpy as np
import pytest
import torch

from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError


def test_round_trip_gives_identical_forcing(reaching_model, tmp_path):
    reaching_model.save(tmp_path / "m")
    loaded = BehaviourLibrary.load(tmp_path / "m")
    z = np.random.default_rng(0).normal(0, 0.2, (20, 6))
    for b in reaching_model.behaviours_:
        np.testing.assert_array_equal(loaded.forcing(b, z), reaching_model.forcing(b, z))
    assert loaded.behaviours_ == reaching_model.behaviours_ and loaded.K == reaching_model.K


@pytest.fixture()
def model_copy(reaching_model, tmp_path):
    return reaching_model.save(tmp_path / "model")


def test_truncated_weights_are_reported(model_copy):
    w = model_copy / "weights.pt"
    w.write_bytes(w.read_bytes()[:1000])
    with pytest.raises(ModelFormatError, match="corrupt or truncated"):
        BehaviourLibrary.load(model_copy)


def test_garbage_metadata_is_reported(model_copy):
    (model_copy / "metadata.json").write_text("{not json")
    with pytest.raises(ModelFormatError, match="not valid JSON"):
        BehaviourLibrary.load(model_copy)


def test_missing_folder_and_files(tmp_path):
    with pytest.raises(ModelFormatError, match="does not exist"):
        BehaviourLibrary.load(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelFormatError, match="missing"):
        BehaviourLibrary.load(tmp_path / "empty")


def test_incompatible_architecture_is_reported(model_copy):
    meta = json.loads((model_copy / "metadata.json").read_text())
    meta["hidden"] = [h + 1 for h in meta["hidden"]]
    (model_copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError, match="do not match the architecture"):
        BehaviourLibrary.load(model_copy)


def test_wrong_version_is_reported(model_copy):
    meta = json.loads((model_copy / "metadata.json").read_text())
    meta["version"] = 99
    (model_copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError, match="version 99"):
        BehaviourLibrary.load(model_copy)


class _Exploit:
    def __reduce__(self):
        return (shutil.copy, ("/etc/hostname", self.target))


def test_pickled_code_is_never_executed(model_copy, tmp_path):
    marker = tmp_path / "pwned"
    bad = _Exploit()
    bad.target = str(marker)
    payload = pickle.dumps({"R": bad, "D": {}, "L": {}})
    import hashlib

    (model_copy / "weights.pt").write_bytes(payload)
    meta = json.loads((model_copy / "metadata.json").read_text())
    meta["weights_sha256"] = hashlib.sha256(payload).hexdigest()  # digest matches: only weights_only protects
    (model_copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError, match="tensor-only"):
        BehaviourLibrary.load(model_copy)
    assert not marker.exists()


def test_non_finite_weights_are_reported(model_copy, reaching_model):
    states = {b: reaching_model.networks_[b].state_dict() for b in reaching_model.behaviours_}
    states["R"]["net.0.weight"] = torch.full_like(states["R"]["net.0.weight"], float("nan"))
    import hashlib
    import io

    buf = io.BytesIO()
    torch.save(states, buf)
    (model_copy / "weights.pt").write_bytes(buf.getvalue())
    meta = json.loads((model_copy / "metadata.json").read_text())
    meta["weights_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (model_copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError, match="non-finite"):
        BehaviourLibrary.load(model_copy)


# ---------------------------------------------------------------------------------------------------------------
# metadata and weights out of range: ModelFormatError with the reason, never a traceback or a model that never
# decides
# ---------------------------------------------------------------------------------------------------------------
def _edit_meta(folder, **changes):
    meta = json.loads((folder / "metadata.json").read_text())
    for k, v in changes.items():
        if k == "hyper":
            meta["hyperparameters"].update(v)
        else:
            meta[k] = v
    (folder / "metadata.json").write_text(json.dumps(meta))


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"activation": "sigmoid"}, r"activation: .*'tanh' or 'relu'"),
        ({"activation": 3}, r"activation"),
        ({"K": float("nan")}, r"K: "),
        ({"K": 0.0}, r"K: .*greater than 0"),
        ({"K": "10"}, r"K: must be a number"),
        ({"D": -1e300}, r"D: .*greater than 0"),
        ({"D": float("inf")}, r"D: "),
        ({"dim": -3}, r"dim: .*greater than or equal to 1"),
        ({"hidden": [32, -32]}, r"hidden\.1: .*greater than or equal to 1"),
        ({"hidden": [10**9]}, r"hidden\.0: .*less than or equal to 4096"),
        ({"behaviours": []}, r"behaviours: "),
        ({"behaviours": ["R", "R", "L"]}, r"appears twice"),
        ({"weights_sha256": 5}, r"weights_sha256"),
        ({"hyper": {"learning_rate": "fast"}}, r"hyperparameters\.learning_rate: must be a number"),
        ({"hyper": {"max_epochs": float("inf")}}, r"hyperparameters\.max_epochs: "),
        ({"hyper": {"smoothing_window": float("inf")}}, r"hyperparameters\.smoothing_window: "),
        ({"hyper": {"patience": None}}, r"hyperparameters\.patience: must be a number"),
        ({"hyperparameters": "none"}, r"hyperparameters"),
    ],
)
def test_metadata_out_of_range_is_a_model_format_error(model_copy, changes, match):
    _edit_meta(model_copy, **changes)
    with pytest.raises(ModelFormatError, match=match) as info:
        BehaviourLibrary.load(model_copy)
    assert "\n" not in str(info.value) and "metadata.json" in str(info.value)


def test_deeply_nested_metadata_is_a_model_format_error(model_copy):
    text = (model_copy / "metadata.json").read_text()
    (model_copy / "metadata.json").write_text(text[:-1] + ', "training_extra": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ModelFormatError, match="nested too deeply"):
        BehaviourLibrary.load(model_copy)


def _write_states(folder, states):
    import hashlib
    import io

    buf = io.BytesIO()
    torch.save(states, buf)
    (folder / "weights.pt").write_bytes(buf.getvalue())
    _edit_meta(folder, weights_sha256=hashlib.sha256(buf.getvalue()).hexdigest())


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda sd: sd["net.2.weight"].mul_(1e30), r"magnitude 9.56e\+29 \(more than"),
        (lambda sd: sd["in_std"].zero_(), r"normalisation scale"),
        (lambda sd: sd["out_std"].neg_(), r"normalisation scale"),
    ],
)
def test_implausible_weights_are_reported(model_copy, reaching_model, edit, match):
    states = {
        b: {k: v.clone() for k, v in reaching_model.networks_[b].state_dict().items()}
        for b in reaching_model.behaviours_
    }
    edit(states["D"])
    _write_states(model_copy, states)
    with pytest.raises(ModelFormatError, match=match):
        BehaviourLibrary.load(model_copy)


def test_older_and_minimal_metadata_still_load(model_copy):
    meta = json.loads((model_copy / "metadata.json").read_text())
    meta.pop("hyperparameters")
    meta["training"] = {"seconds": float("inf"), "nested": {"a": [1, 2, {"b": None}]}}
    meta["units"] = "m"  # keys this reader does not know are kept for other readers and ignored
    (model_copy / "metadata.json").write_text(json.dumps(meta))
    lib = BehaviourLibrary.load(model_copy)
    assert lib.behaviours_ == ["R", "D", "L"] and lib.training_report_["seconds"] == float("inf")


# ---------------------------------------------------------------------------------------------------------------
# atomic save
# ---------------------------------------------------------------------------------------------------------------
def _forcing(lib):
    z = np.random.default_rng(1).normal(0, 0.2, (5, 6))
    return np.vstack([lib.forcing(b, z) for b in lib.behaviours_])


def _other_model(reaching_model):
    import copy

    other = copy.deepcopy(reaching_model)
    with torch.no_grad():
        for net in other.networks_.values():
            net.net[-1].bias.add_(0.1)
    other._stacked = None
    return other


@pytest.mark.parametrize("fail_at", ["write", "fsync_dir", "exchange", "cleanup"])
def test_a_save_that_fails_at_any_step_leaves_a_loadable_model(reaching_model, tmp_path, monkeypatch, fail_at):
    from dmp_recognition.dmp import library as libmod

    folder = reaching_model.save(tmp_path / "model")
    old = _forcing(BehaviourLibrary.load(folder))
    new_lib = _other_model(reaching_model)

    def boom(*_a, **_k):
        raise OSError("injected failure")

    if fail_at == "write":
        real_open = open
        calls = {"n": 0}

        def failing_open(path, *a, **k):
            if str(path).endswith("metadata.json") and ".tmp-" in str(path):
                calls["n"] += 1
                raise OSError("injected failure")
            return real_open(path, *a, **k)

        monkeypatch.setattr("builtins.open", failing_open)
    elif fail_at == "fsync_dir":
        monkeypatch.setattr(libmod, "_fsync_dir", boom)
    elif fail_at == "exchange":
        monkeypatch.setattr(libmod, "_exchange", boom)
    else:  # the exchange happened, deleting the old copy fails: the new model is in place
        monkeypatch.setattr(libmod.shutil, "rmtree", boom)
    with pytest.raises(OSError, match="injected"):
        new_lib.save(folder)
    monkeypatch.undo()
    got = _forcing(BehaviourLibrary.load(folder))
    if fail_at == "cleanup":
        np.testing.assert_array_equal(got, _forcing(new_lib))
    else:
        np.testing.assert_array_equal(got, old)
    new_lib.save(folder)  # the next save cleans up and succeeds
    np.testing.assert_array_equal(_forcing(BehaviourLibrary.load(folder)), _forcing(new_lib))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


KILL_SCRIPT = """
import sys, copy, torch
from dmp_recognition.dmp.library import BehaviourLibrary
lib = BehaviourLibrary.load(sys.argv[1])
print("ready", flush=True)
k = 0
while True:
    with torch.no_grad():
        for net in lib.networks_.values():
            net.net[-1].bias.add_(1e-3)
    lib.save(sys.argv[2])
    k += 1
"""


def test_a_save_killed_at_a_random_moment_leaves_a_loadable_model(reaching_model, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    folder = reaching_model.save(tmp_path / "model")
    rng = np.random.default_rng(3)
    for _ in range(3):
        proc = subprocess.Popen(
            [sys.executable, "-c", KILL_SCRIPT, str(folder), str(folder)],
            stdout=subprocess.PIPE,
            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        )
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(float(rng.uniform(0.2, 0.8)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        lib = BehaviourLibrary.load(folder)  # the old or the new model, complete
        assert lib.behaviours_ == reaching_model.behaviours_
