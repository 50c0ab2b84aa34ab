"""Short seeded run of the recognizer fuzz target (bench/fuzz_recognizer.py): no crash, no hang."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_fuzzer():
    spec = importlib.util.spec_from_file_location("fuzz_recognizer", ROOT / "bench" / "fuzz_recognizer.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_seeded_fuzz_run_finds_no_crash_and_no_hang():
    fuzz = load_fuzzer()
    # the hang threshold is generous (a loaded machine must not fail it); a stall on a time jump took 71 s
    r = fuzz.run(inputs=4000, seconds=20.0, seed=12, hang_ms=10_000.0, quiet=True)
    assert r["crashes"] == 0, r["examples"]
    assert r["hangs"] == 0 and r["internal_errors"] == 0
    assert r["inputs"] >= 500
    # the run exercised the hostile inputs it is meant to
    kinds = r["kinds"]
    assert kinds["valid"] > 0 and kinds["time"] > 0 and kinds["garbage"] > 0 and kinds["wrist"] > 0
    assert r["undecodable"] > 0 and r["implausible"] > 0


def test_fuzzer_command_line_rejects_bad_arguments(capsys):
    fuzz = load_fuzzer()
    with pytest.raises(SystemExit) as info:
        fuzz.main(["--inputs", "0"])
    assert info.value.code == 2
    assert "--inputs must be >= 1" in capsys.readouterr().err
