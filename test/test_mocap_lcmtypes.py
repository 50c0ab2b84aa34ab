"""The committed lcm-gen output (src/dmp_recognition_lcm) matches lcmtypes/*.lcm; the types round-trip."""

import math
import os
import subprocess
from pathlib import Path

import lcm
import pytest

from dmp_recognition_lcm import driver_status_t, marker_frame_t, sim_trial_event_t

ROOT = Path(__file__).resolve().parents[1]
LCM_GEN = Path(lcm.LCM_BIN_DIR) / "lcm-gen"


def test_generated_python_is_up_to_date(tmp_path):
    sources = sorted(str(p) for p in (ROOT / "lcmtypes").glob("*.lcm"))
    assert sources, "no .lcm files"
    subprocess.run([str(LCM_GEN), "--python", "--ppath", str(tmp_path), *sources], check=True, capture_output=True)
    fresh = {p.name: p.read_text() for p in (tmp_path / "dmp_recognition_lcm").glob("*.py")}
    committed = {p.name: p.read_text() for p in (ROOT / "src" / "dmp_recognition_lcm").glob("*.py")}
    assert sorted(fresh) == sorted(committed), (
        "generated files differ from the committed ones; run: lcm-gen --python --ppath src lcmtypes/*.lcm"
    )
    stale = [name for name in fresh if fresh[name] != committed[name]]
    assert not stale, f"out of date: {stale}; run: lcm-gen --python --ppath src lcmtypes/*.lcm"


def test_marker_frame_round_trip():
    m = marker_frame_t()
    m.utime, m.device_time, m.sequence, m.frame_id = 1_700_000_000_000_000, 12.5, 7, "world"
    m.num_markers = 2
    m.tcm_id, m.led_id, m.name = [1, 1], [1, 2], ["wrist", ""]
    m.position = [[0.1, -0.2, 1.0], [math.nan, math.nan, math.nan]]
    m.visible = [True, False]
    m.status = [marker_frame_t.STATUS_VISIBLE, marker_frame_t.STATUS_OCCLUDED]
    d = marker_frame_t.decode(m.encode())
    assert d.utime == m.utime and d.sequence == 7 and d.frame_id == "world"
    assert list(d.name) == ["wrist", ""] and list(d.visible) == [True, False] and list(d.status) == [0, 1]
    assert list(d.position[0]) == [0.1, -0.2, 1.0] and all(math.isnan(v) for v in d.position[1])


def test_wrong_type_is_rejected():
    s = driver_status_t()
    with pytest.raises(ValueError):
        marker_frame_t.decode(s.encode())
    e = sim_trial_event_t()
    e.event = "start"
    assert sim_trial_event_t.decode(e.encode()).event == "start"


def test_lcm_gen_is_the_wheels():
    out = subprocess.run([str(LCM_GEN), "--version"], capture_output=True, text=True, env=dict(os.environ))
    assert "1.5.3" in (out.stdout + out.stderr)


@pytest.mark.parametrize(
    "first, second",
    [
        ("dmp_recognition_lcm", "dmp_recognition.msg"),
        ("dmp_recognition.msg", "dmp_recognition_lcm"),
        ("dmp_recognition_lcm", "dmp_recognition.srv"),
    ],
)
def test_lcm_types_and_ros_messages_import_in_either_order(first, second):
    """catkin's shim of dmp_recognition_lcm puts the source folder first on sys.path; the ROS messages (devel
    space) must still import after it (fresh interpreter: import order matters only there)."""
    import sys

    probe = subprocess.run(
        [sys.executable, "-c", "import dmp_recognition.msg, dmp_recognition.srv"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if probe.returncode != 0:
        pytest.skip("ROS messages are not built (no catkin devel space on PYTHONPATH)")
    out = subprocess.run(
        [sys.executable, "-c", f"import {first}; import {second}; import dmp_recognition.mocap"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
