"""The on-disk trial format, the generator's documented properties, the 60/40 split and LASA."""

import json

import numpy as np
import pytest

from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, read_trials, write_trials
from dmp_recognition.preprocessing import speed


def test_round_trip_keeps_everything(tmp_path, reaching_set):
    small = TrialSet(
        trials=reaching_set.trials[::25],
        objects=reaching_set.objects,
        behaviours=reaching_set.behaviours,
        generator=reaching_set.generator,
    )
    write_trials(tmp_path, small)
    back = read_trials(tmp_path)
    assert [tr.trial_id for tr in back.trials] == [tr.trial_id for tr in small.trials]
    for a, b in zip(small.trials, back.trials):
        np.testing.assert_allclose(a.t, b.t, rtol=1e-8)
        np.testing.assert_allclose(a.hand, b.hand, rtol=1e-7, atol=1e-9)  # NaN rows survive (equal_nan)
        assert np.array_equal(np.isnan(a.hand), np.isnan(b.hand))
        assert a.label == b.label and a.split == b.split
        for name in a.objects:
            np.testing.assert_allclose(a.objects[name], b.objects[name], atol=1e-9)
    assert back.generator["seed"] == 2010
    assert [tr.trial_id for tr in read_trials(tmp_path, split="test").trials] == [
        tr.trial_id for tr in small.trials if tr.split == "test"
    ]


def test_bad_trial_folders_are_reported(tmp_path):
    with pytest.raises(TrialFormatError, match="no trial manifest"):
        read_trials(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(TrialFormatError, match="not a dmp_recognition.trials manifest"):
        read_trials(tmp_path)
    with pytest.raises(TrialFormatError, match="shape"):
        Trial(t=np.arange(3.0), hand=np.zeros((4, 3)), objects={})
    with pytest.raises(TrialFormatError, match="not among"):
        Trial(t=np.arange(3.0), hand=np.zeros((3, 3)), objects={"A": np.zeros(3)}, object="B")


def test_split_is_sixty_forty_per_class(reaching_set):
    assert len(reaching_set.trials) == 300
    for c in reaching_set.classes:
        tr = [t for t in reaching_set.trials if t.label == c]
        assert len(tr) == 50 and sum(t.split == "train" for t in tr) == 30


def test_generator_realism(reaching_set):
    tr = reaching_set.trials[0]
    s = speed(tr.t, tr.hand)
    assert s[3:8].max() < 0.05 and s[-8:-3].max() < 0.05  # rests at both ends, so trimming matters
    peak = int(np.argmax(s))
    assert 5 < peak < len(s) - 5  # bell-shaped: peak inside the motion
    durations = [t.meta["duration"] for t in reaching_set.trials]
    assert 0.8 < min(durations) and max(durations) < 2.0 and np.std(durations) > 0.1
    assert any(t.meta["weak_curvature"] for t in reaching_set.trials)
    assert sum(t.meta["dropped_frames"] for t in reaching_set.trials) > 0


def test_generator_is_reproducible_and_stress_switches_work():
    p = ReachingParameters(repetitions=2)
    a, b = generate_reaching(p, seed=5), generate_reaching(p, seed=5)
    np.testing.assert_array_equal(np.nan_to_num(a.trials[3].hand), np.nan_to_num(b.trials[3].hand))
    fast = generate_reaching(ReachingParameters(repetitions=2, speed_scale=(1.4, 1.4)), seed=5)
    assert fast.trials[0].meta["duration"] == pytest.approx(a.trials[0].meta["duration"] / 1.4, rel=1e-9)


def test_lasa_loader():
    from dmp_recognition.datasets.lasa import load_lasa, shape_names

    names = shape_names()
    assert len(names) == 26 and not any(n.startswith("Multi") for n in names)
    ts = load_lasa(shapes=names[:2])
    assert len(ts.train) == 8 and len(ts.test) == 6 and ts.dim == 2
    for tr in ts.trials:
        assert np.linalg.norm(tr.hand[-1]) < 1e-6  # every demo ends at the origin (the goal)


def _small_set(tmp_path):
    from dmp_recognition.datasets.trials import TrialSet, write_trials

    tr = Trial(
        t=np.arange(5) / 30.0,
        hand=np.zeros((5, 3)),
        objects={"LO": np.ones(3)},
        behaviour="R",
        object="LO",
        trial_id="R_LO_000",
        split="train",
    )
    write_trials(tmp_path / "set", TrialSet(trials=[tr], objects=["LO"], behaviours=["R"]))
    return tmp_path / "set"


def _edit_manifest(folder, **changes):
    m = json.loads((folder / "manifest.json").read_text())
    m.update(changes)
    (folder / "manifest.json").write_text(json.dumps(m))
    return m


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"trials": 5}, r"manifest.json: trials: Input should be a valid list"),
        ({"trials": [5]}, r"manifest.json: trials.0: "),
        ({"trials": [{"id": "a"}]}, r"manifest.json: trials.0.file: missing required key"),
        ({"dim": "3"}, r"manifest.json: dim: must be a number"),
        ({"dim": -1}, r"manifest.json: dim: "),
        ({"objects": "LO"}, r"manifest.json: objects: "),
        ({"rate_hz": float("inf")}, r"manifest.json: rate_hz: "),
        ({"rate_hz": 0}, r"manifest.json: rate_hz: "),
    ],
)
def test_malformed_manifests_are_one_line_errors(tmp_path, changes, match):
    folder = _small_set(tmp_path)
    _edit_manifest(folder, **changes)
    with pytest.raises(TrialFormatError, match=match) as info:
        read_trials(folder)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "file", ["../../../../etc/passwd", "/etc/passwd", "trials/../../outside.csv", "link/secret.csv"]
)
def test_trial_files_must_stay_inside_their_folder(tmp_path, file):
    folder = _small_set(tmp_path)
    secret = tmp_path / "outside.csv"
    secret.write_text("t,hand_0\nroot:x:0:0:SECRET\n")
    (folder / "link").symlink_to(tmp_path)
    (tmp_path / "secret.csv").write_text("SECRET")
    m = json.loads((folder / "manifest.json").read_text())
    m["trials"][0]["file"] = file
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(TrialFormatError, match=r"trials.0.file: (points outside|must be a path relative)") as info:
        read_trials(folder)
    assert "SECRET" not in str(info.value) and "root:" not in str(info.value)


def test_backup_name_is_utc_and_unique(tmp_path):
    import datetime

    from dmp_recognition.datasets.trials import backup_name

    now = datetime.datetime(2026, 12, 18, 0, 42, 1, tzinfo=datetime.UTC)
    first = backup_name(tmp_path / "reaching", now)
    assert first.name == "reaching.bak-20261218T004201Z"
    first.mkdir()
    assert backup_name(tmp_path / "reaching", now).name == "reaching.bak-20261218T004201Z-1"
