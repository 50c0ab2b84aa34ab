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
