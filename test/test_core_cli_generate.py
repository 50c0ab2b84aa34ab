"""generate --generator: the second generator from the command line, and its option checks."""

import json

import pytest

from dmp_recognition.cli import generate


def test_second_generator_writes_its_own_trials(tmp_path):
    out = tmp_path / "alt"
    assert generate.main(["--generator", "reaching_alt", "--repetitions", "2", "--seed", "3", "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    trials = manifest["trials"]
    assert len(trials) == 12  # 2 per class, 6 classes
    assert "reaching_alt" in json.dumps(manifest)
    ref = tmp_path / "ref"
    assert generate.main(["--repetitions", "2", "--seed", "3", "--out", str(ref)]) == 0
    ref_trials = json.loads((ref / "manifest.json").read_text())["trials"]
    assert (out / trials[0]["file"]).read_text() != (ref / ref_trials[0]["file"]).read_text()


def test_stress_options_are_refused_for_the_second_generator(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        generate.main(["--generator", "reaching_alt", "--noise-scale", "2", "--out", str(tmp_path / "x")])
    assert info.value.code == 2
    assert "apply to --generator reaching" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
