"""LCM side and launch helpers of the recognizer node: FrameQueue, LcmReceiver (private LCM URL), the replay
wrapper around lcm-logplayer, bridge_run, the demo's trial source, and the node's start-up checks."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from dmp_recognition.ros import bridge_demo, bridge_logplayer, bridge_run
from dmp_recognition.ros.bridge_lcm import FrameQueue, LcmReceiver
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import StartupError, UnknownModeError, build_pipeline, load_library
from dmp_recognition.testing.mocap import unique_lcm_url

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "test" / "data" / "vz4000_reaching.lcmlog"
SIDECAR = ROOT / "test" / "data" / "vz4000_reaching.json"


def test_frame_queue_drops_oldest_and_counts():
    q = FrameQueue(3)
    for k in range(5):
        q.put(k)
    assert len(q) == 3 and q.overflows == 2 and q.high_water == 3
    assert [q.get(0.01) for _ in range(3)] == [2, 3, 4]
    t0 = time.monotonic()
    assert q.get(0.05) is None and time.monotonic() - t0 >= 0.04
    threading.Timer(0.05, q.put, args=("late",)).start()
    assert q.get(2.0) == "late"
    with pytest.raises(ValueError):
        FrameQueue(0)


def test_lcm_receiver_queues_raw_messages_of_its_channels():
    import lcm

    url = unique_lcm_url()
    q = FrameQueue(100)
    rx = LcmReceiver(url, ["VZ4000_FRAMES", "VZ4000_STATUS"], q).start()
    try:
        lc = lcm.LCM(url)
        lc.publish("VZ4000_FRAMES", b"frame")
        lc.publish("VZ4000_FRAMES_OTHER", b"not subscribed (exact channel names)")
        lc.publish("VZ4000_STATUS", b"status")
        got = [q.get(2.0), q.get(2.0)]
        assert [(g.channel, g.data) for g in got] == [("VZ4000_FRAMES", b"frame"), ("VZ4000_STATUS", b"status")]
        assert all(abs(g.wall - time.time()) < 2.0 for g in got)
        assert q.get(0.2) is None
        assert rx.alive and rx.received == {"VZ4000_FRAMES": 1, "VZ4000_STATUS": 1}
    finally:
        rx.stop()
    assert not rx.alive


def test_lcm_receiver_reports_a_bad_url():
    from dmp_recognition.mocap.errors import LcmOpenError

    with pytest.raises(LcmOpenError, match="nosuchprovider"):
        LcmReceiver("nosuchprovider://x", ["A"], FrameQueue(1))


def test_player_command_refuses_the_default_url_and_bad_input(tmp_path):
    log = tmp_path / "x.lcmlog"
    log.write_bytes(b"")
    for url in ("", "udpm://239.255.76.67:7667", "udpm://239.255.76.67:7667?ttl=1"):
        with pytest.raises(bridge_logplayer.ReplayError, match="refusing LCM URL"):
            bridge_logplayer.player_command(str(log), url)
    with pytest.raises(bridge_logplayer.ReplayError, match="no LCM log"):
        bridge_logplayer.player_command(str(tmp_path / "missing"), "udpm://239.255.76.67:7711?ttl=0")
    with pytest.raises(bridge_logplayer.ReplayError, match="speed"):
        bridge_logplayer.player_command(str(log), "udpm://239.255.76.67:7711?ttl=0", speed=0)
    cmd = bridge_logplayer.player_command(str(log), "udpm://239.255.76.67:7711?ttl=0", 2.0, "^A$")
    assert Path(cmd[0]).name == "lcm-logplayer" and Path(cmd[0]).is_file()
    assert cmd[1:] == ["--speed=2", "--lcm-url=udpm://239.255.76.67:7711?ttl=0", "--regexp=^A$", str(log)]
    assert (
        bridge_logplayer.main(
            [str(tmp_path / "missing"), "--lcm-url", "udpm://239.255.76.67:7711?ttl=0", "--wait-for", "none"]
        )
        == 2
    )


def test_replay_plays_the_shipped_log():
    """The wrapper plays the recorded log (fast) on a private URL: every frame arrives, in order."""
    from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame

    side = json.loads(SIDECAR.read_text())
    url = unique_lcm_url()
    with LcmCollector(url, {"VZ4000_FRAMES": decode_marker_frame}) as col:
        rc = bridge_logplayer.main(
            [str(LOG), "--lcm-url", url, "--speed", "20", "--channels", "^VZ4000_FRAMES$", "--wait-for", "none"]
        )
        assert rc == 0
        assert col.wait_for("VZ4000_FRAMES", side["num_frames"], timeout_s=5.0)
        seq = [f.sequence for f in col.get("VZ4000_FRAMES")]
    assert seq == sorted(seq) and len(seq) == side["num_frames"]


def test_bridge_run_strips_ros_arguments_and_checks_the_module(capsys):
    assert bridge_run.strip_ros_args(["--source", "udp://0.0.0.0:9090", "__name:=drv", "__log:=/x", "a:=b"]) == [
        "--source",
        "udp://0.0.0.0:9090",
    ]
    assert bridge_run.main(["os.path"]) == 2
    assert "refusing module" in capsys.readouterr().err
    assert bridge_run.main(["dmp_recognition.nope"]) == 2
    assert bridge_run.main(["dmp_recognition.ros.params"]) == 2
    assert "has no main" in capsys.readouterr().err
    # a module's main gets the arguments without the ROS ones
    assert bridge_run.main(["dmp_recognition.ros.bridge_env_loader", "__name:=x"]) == 2
    assert "usage" in capsys.readouterr().err


def test_demo_trial_source(tmp_path, reaching_set):
    order = bridge_demo.interleave(reaching_set.test)
    assert [tr.label for tr in order[:6]] == sorted(
        {tr.label for tr in reaching_set.test}, key=[tr.label for tr in order[:6]].index
    )
    assert len({tr.label for tr in order[:6]}) == 6 and len(order) == len(reaching_set.test)
    folder = bridge_demo.reaching_test_folder(root=tmp_path)
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [t["id"] for t in manifest["trials"]] == [tr.trial_id for tr in order]
    stamp = (folder / "manifest.json").stat().st_mtime_ns
    assert bridge_demo.reaching_test_folder(root=tmp_path) == folder
    assert (folder / "manifest.json").stat().st_mtime_ns == stamp, "written once"


def test_node_startup_checks(tmp_path):
    with pytest.raises(StartupError, match="no such folder"):
        build_pipeline(load_params({"model_path": str(tmp_path / "missing")}))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "metadata.json").write_text("{not json")
    with pytest.raises(StartupError, match="cannot load the model .*bad.*not valid JSON"):
        build_pipeline(load_params({"model_path": str(tmp_path / "bad")}))
    with pytest.raises(UnknownModeError, match="not a recognizer mode"):
        build_pipeline(load_params({"model_path": "test/data/model_reaching", "mode": "nope"}))
    pipe = build_pipeline(load_params({"model_path": "test/data/model_reaching", "upsilon": 2.2}))
    assert pipe.threshold == 2.2 and pipe.library.behaviours_ == ["R", "D", "L"]


@pytest.mark.training
def test_load_library_refuses_a_2d_model(tmp_path):
    import numpy as np

    from dmp_recognition.dmp.library import BehaviourLibrary, Demonstration

    t = np.arange(40) / 30.0
    x = np.stack([np.linspace(0.0, 0.3, 40) ** 1.5, np.linspace(0.0, 0.2, 40)], axis=1)
    lib = BehaviourLibrary(hidden=(4,), max_epochs=2, patience=1, progress=False, speed_threshold=None)
    lib.fit([Demonstration(t, x, x[-1], "A")]).save(tmp_path / "flat")
    with pytest.raises(StartupError, match="2-D; the marker frames are 3-D"):
        load_library(tmp_path / "flat")


# ---------------------------------------------------------------- ROS input (marker_input) and the bag tools
def _log_frames(n: int = 200) -> list:
    import lcm

    from dmp_recognition.mocap.lcm_io import decode_marker_frame

    out = []
    log = lcm.EventLog(str(LOG), "r")
    for ev in log:
        if ev.channel == "VZ4000_FRAMES":
            out.append((ev.data, decode_marker_frame(ev.data)))
            if len(out) >= n:
                break
    log.close()
    return out


def test_marker_frame_message_round_trip_restores_the_lcm_bytes():
    """Frame -> MarkerFrame message -> frame gives back the driver's bytes, occluded markers included."""
    pytest.importorskip("dmp_recognition.msg")
    from dmp_recognition.ros.marker_input import encode_frame, frame_to_msg, msg_to_frame

    frames = _log_frames()
    assert any(not f.visible.all() for _, f in frames), "the log should contain occluded markers"
    for data, f in frames:
        msg = frame_to_msg(f)
        assert msg.header.frame_id == f.frame_id and msg.header.stamp.to_nsec() == f.utime * 1000
        back = msg_to_frame(msg)
        assert encode_frame(back) == data
    # a recording made before MarkerFrame had a status field: status from visibility
    data, f = next((d, f) for d, f in frames if not f.visible.all())
    msg = frame_to_msg(f)
    msg.status = []
    back = msg_to_frame(msg)
    assert back.visible.tolist() == f.visible.tolist() and set(back.status[~back.visible].tolist()) == {1}


def test_ros_input_queues_frames_and_drops_malformed_messages():
    pytest.importorskip("dmp_recognition.msg")
    from dmp_recognition.ros.marker_input import MarkerMessageError, RosMarkerInput, frame_to_msg, msg_to_frame

    ((data, f),) = _log_frames(1)
    q = FrameQueue(10)
    inp = RosMarkerInput("marker_frames", "VZ4000_FRAMES", q)
    inp._on_msg(frame_to_msg(f))
    item = q.get(0.1)
    assert item.channel == "VZ4000_FRAMES" and item.data == data and inp.received["VZ4000_FRAMES"] == 1
    bad = frame_to_msg(f)
    bad.visible = bad.visible[:-1]
    with pytest.raises(MarkerMessageError, match="visible"):
        msg_to_frame(bad)
    inp._on_msg(bad)
    assert inp.invalid == 1 and "visible" in inp.last_invalid and len(q) == 0


def test_open_input_follows_input_source():
    from dmp_recognition.ros.marker_input import RosMarkerInput, open_input
    from dmp_recognition.ros.params import ParameterError

    p = load_params({"model_path": "models/reaching_paper", "input": {"source": "ros", "topic": "frames_in"}})
    inp = open_input(p, ["VZ4000_FRAMES"], FrameQueue(10))
    assert isinstance(inp, RosMarkerInput) and inp.topic == "frames_in"
    p = load_params({"model_path": "models/reaching_paper", "input": {"lcm_url": unique_lcm_url()}})
    inp = open_input(p, ["VZ4000_FRAMES"], FrameQueue(10))
    try:
        assert isinstance(inp, LcmReceiver)
    finally:
        inp.stop()
    with pytest.raises(ParameterError, match="source"):
        load_params({"model_path": "models/reaching_paper", "input": {"source": "rosbag"}})


def test_shipped_bag_holds_the_shipped_log(tmp_path):
    """test/data/vz4000_reaching.bag is tools/lcm_log_to_bag.py of the shipped log (regenerated bag: same
    messages), and the tool refuses a missing log with one line."""
    rosbag = pytest.importorskip("rosbag")
    import subprocess
    import sys

    out = tmp_path / "x.bag"
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "lcm_log_to_bag.py"), str(LOG), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr

    def messages(path):
        with rosbag.Bag(str(path)) as b:
            return [
                (t, m.header.stamp, m.sequence, m.device_time, tuple(m.names), tuple(m.visible))
                for t, m, _ in b.read_messages()
            ]

    assert messages(out) == messages(ROOT / "test" / "data" / "vz4000_reaching.bag")
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "lcm_log_to_bag.py"),
            str(tmp_path / "none.lcmlog"),
            str(tmp_path / "y.bag"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no such LCM log" in r.stderr


def test_bag_player_command_and_errors(tmp_path, capsys):
    from dmp_recognition.ros import bridge_bagplay

    assert bridge_bagplay.play_command("a.bag", 3.0, ["/x=/y"]) == [
        "rosbag",
        "play",
        "--rate",
        "3",
        "--quiet",
        "a.bag",
        "/x:=/y",
    ]
    with pytest.raises(ValueError, match="FROM=TO"):
        bridge_bagplay.play_command("a.bag", 1.0, ["/x"])
    assert bridge_bagplay.main([str(tmp_path / "none.bag")]) == 2
    assert "no such bag" in capsys.readouterr().err
    bag = tmp_path / "b.bag"
    bag.write_bytes(b"")
    assert bridge_bagplay.main([str(bag), "--speed", "0"]) == 2
    assert bridge_bagplay.main([str(bag), "--remap", "nope"]) == 2
