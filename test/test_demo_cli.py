"""`make demo` end to end, briefly: free-port master, demo.launch, per-trial lines, summary, clean shutdown."""

import os
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_demo_prints_each_trial_and_the_summary_and_shuts_down(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_MASTER_URI", None)
    out = subprocess.run([sys.executable, "-m", "dmp_recognition.cli.demo", "--trials", "2", "--rest", "1.5",
                          "--model", str(ROOT / "test" / "data" / "model_reaching")],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    lines = out.stdout.splitlines()
    trials = [ln for ln in lines if ln.startswith("[")]
    assert len(trials) == 2, out.stdout
    # the first two interleaved test trials are R(LO) and R(RO); each line names the truth and the outcome
    assert "true R(LO)" in trials[0] and "true R(RO)" in trials[1]
    assert all(("decided" in ln and "% of the motion" in ln) or "no decision" in ln for ln in trials)
    assert any(ln.startswith("summary: ") and "accuracy" in ln for ln in lines)
    assert "demo stopped: roslaunch and roscore shut down" in out.stdout
    # the demo's master is gone: its port refuses connections
    port = int(out.stdout.split("ROS master: http://127.0.0.1:")[1].split()[0])
    with socket.socket() as s:
        s.settimeout(2.0)
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_recommended_and_unknown_options_choose_the_shipped_models(monkeypatch):
    import pytest

    from dmp_recognition.cli import demo
    from dmp_recognition.ros import demo as ros_demo

    seen = {}
    monkeypatch.setattr(ros_demo, "run_demo", lambda **kw: seen.update(kw) or 0)
    assert demo.main(["--recommended"]) == 0
    assert seen["mode"] == "reanchored" and seen["upsilon"] == demo.RECOMMENDED_UPSILON
    assert seen["model"].endswith("test/data/model_reaching_ft") and Path(seen["model"], "metadata.json").exists()
    assert "rest_check_reaching.json" in seen["mode_params"] and "horizon: 3" in seen["mode_params"]
    assert demo.main(["--recommended", "--unknown", "L"]) == 0
    assert seen["model"].endswith("model_reaching_ft_RD") and "rest_check_reaching_RD.json" in seen["mode_params"]
    assert demo.main(["--mode", "reanchored", "--mode-params", "{horizon: 5}"]) == 0
    assert seen["mode_params"] == "{horizon: 5}" and seen["model"] is None
    with pytest.raises(SystemExit):
        demo.main(["--unknown", "L"])
