"""A short seeded run of every target of bench/fuzz_mocap.py (parsers, processing, the driver over UDP, TCP and a
pty): no crash, no invariant violation, no hang. ``make fuzz`` runs the long version."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fuzz_mocap", ROOT / "bench" / "fuzz_mocap.py")
fuzz = importlib.util.module_from_spec(_spec)
sys.modules["fuzz_mocap"] = fuzz  # dataclasses look their module up there
_spec.loader.exec_module(fuzz)


@pytest.mark.parametrize("target", fuzz.TARGETS)
def test_short_seeded_fuzz_run_finds_nothing(target):
    rep = fuzz.run(target, n_inputs=1000, seconds=3.0, seed=20_10, hang_s=10.0)
    assert rep.inputs >= 200, rep
    assert not rep.failed, rep.first_failure
    assert rep.notes["parse_errors"] > 0 or target == "processing"  # the mutations did reach the parser
    assert rep.frames > 0  # and valid frames still get through


def test_the_fuzzer_would_see_a_crash(monkeypatch):
    """The harness counts an exception out of the parser as a crash (it is not swallowed)."""

    def boom(self, data):
        raise OverflowError("planted")

    monkeypatch.setattr(fuzz.AstrobeeFraming, "feed_datagram", boom)
    rep = fuzz.run("astrobee", n_inputs=50, seconds=2.0, seed=1, hang_s=10.0)
    assert (
        rep.crashes == 50
        and "planted" in rep.first_failure
        and fuzz.main(["--target", "processing", "--inputs", "10"]) == 0
    )
