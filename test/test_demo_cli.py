"""`make demo` end to end, briefly: free-port master, demo.launch, per-trial lines, summary, clean shutdown."""

import os
import socket
import subprocess
import sys
from pathlib import Path

from dmp_recognition.local_ports import free_port

ROOT = Path(__file__).resolve().parents[1]


def test_demo_prints_each_trial_and_the_summary_and_shuts_down(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_MASTER_URI", None)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "dmp_recognition.cli.demo",
            "--trials",
            "2",
            "--rest",
            "1.5",
            "--model",
            str(ROOT / "test" / "data" / "model_reaching"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=240,
    )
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
    assert seen["mode_params"] == "{horizon: 5}" and seen["model"].endswith("test/data/model_reaching")
    with pytest.raises(SystemExit):
        demo.main(["--unknown", "L"])


def _demo(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "dmp_recognition.cli.demo", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
    )


def test_a_missing_model_is_an_error_naming_the_path_and_the_training_command(tmp_path):
    typo = tmp_path / "typo"
    out = _demo("--model", str(typo), "--timeout", "5")
    assert out.returncode == 2, out.stdout + out.stderr
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("demo: error: no behaviour library at " + str(typo)), out.stderr
    assert f"python -m dmp_recognition.cli.train --generate --out {typo}" in err[0]
    assert not typo.exists() and "starting: roslaunch" not in out.stdout  # nothing trained, no stack started


def test_train_model_refuses_to_overwrite_and_needs_a_folder(tmp_path):
    out = _demo("--model", str(ROOT / "test" / "data" / "model_reaching"), "--train-model")
    assert out.returncode == 2 and "never overwrites" in out.stderr, out.stderr
    out = _demo("--train-model")
    assert out.returncode == 2 and "--train-model needs --model" in out.stderr, out.stderr
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metadata.json").write_text("{")
    out = _demo("--model", str(bad))
    assert out.returncode == 2 and "not valid JSON" in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_train_model_keeps_to_the_timeout_and_leaves_nothing_behind(tmp_path):
    target = tmp_path / "new_model"
    out = _demo("--model", str(target), "--train-model", "--timeout", "3")
    assert out.returncode == 2, out.stdout + out.stderr
    assert "training did not finish within --timeout 3 s" in out.stderr and not target.exists()


def _signals(episode, state, elapsed):
    from types import SimpleNamespace

    return SimpleNamespace(episode=episode, state=state, elapsed=elapsed)


def test_live_input_prints_one_line_per_episode_on_the_episode_scale(monkeypatch):
    from types import SimpleNamespace

    from dmp_recognition.ros import demo as ros_demo

    monkeypatch.setattr(ros_demo, "REACTION_WAIT_S", 60.0)
    lines = []
    m = ros_demo.DemoMonitor({}, printer=lines.append, live=True, rest_duration=0.3)
    idle, observing, decided, rejected = 0, 1, 2, 3
    m.on_signals(_signals(1, idle, 0.0))
    for k in range(1, 10):
        m.on_signals(_signals(1, observing if k < 5 else decided, k * 0.1))
        if k == 5:
            stamp = SimpleNamespace(to_sec=lambda: 100.0)
            m.on_decision(
                SimpleNamespace(episode=1, behaviour="R", object="LO", latency=0.3, header=SimpleNamespace(stamp=stamp))
            )
    m.on_reaction(SimpleNamespace(kind=0, step="", reason="", episode=1))
    m.on_signals(_signals(1, idle, 0.0))  # episode 1 ended at rest after 0.9 s: 0.6 s of motion
    assert lines == []  # its reaction still runs
    m.on_reaction(SimpleNamespace(kind=2, step="", reason="", episode=1))
    assert len(lines) == 1 and lines[0].startswith("[ 1] episode 1  -> decided R(LO)")
    assert "after 0.30 s from onset, at  50.0 % of the motion; robot: started, done" in lines[0]
    m.on_signals(_signals(2, rejected, 0.8))
    m.on_signals(_signals(2, idle, 0.0))
    m.on_signals(_signals(3, observing, 0.1))  # still running when the user stops the demo
    m.flush()
    assert lines[1].startswith("[ 2] episode 2  -> REJECTED: no known action")
    assert lines[2].startswith("[ 3] episode 3  -> no decision") and len(lines) == 3
    s = m.summary()
    assert (s["trials"], s["decided"], s["rejected"], s["reactions_done"]) == (3, 1, 1, 1)
    assert abs(s["earliness_all"] - 0.5) < 1e-9
    assert m.summary_line().startswith("summary: 3 episodes, 1 decided, 1 rejected")


def test_a_trial_line_waits_for_the_end_of_its_reaction(monkeypatch):
    from types import SimpleNamespace

    from dmp_recognition.ros import demo as ros_demo

    monkeypatch.setattr(ros_demo, "REACTION_WAIT_S", 60.0)
    lines = []
    m = ros_demo.DemoMonitor({}, printer=lines.append)

    def sim(event, index, trial_id="", label=("", "")):
        m.on_sim_event(
            SimpleNamespace(
                event=event,
                num_trials=3,
                trial_index=index,
                trial_id=trial_id,
                behaviour=label[0],
                object=label[1],
                utime=0,
                device_time=0.0,
            )
        )

    def reaction(kind, episode):
        m.on_reaction(SimpleNamespace(kind=kind, step="", reason="", episode=episode))

    stamp = SimpleNamespace(to_sec=lambda: 0.0)
    for i, label in enumerate((("L", "LO"), ("R", "RO"), ("D", "LO"))):
        sim("start", i, f"T{i}", label)
        m.on_decision(
            SimpleNamespace(
                episode=i + 1, behaviour=label[0], object=label[1], latency=0.9, header=SimpleNamespace(stamp=stamp)
            )
        )
        reaction(0, i + 1)
        if i == 1:  # trial 1's reaction ends while trial 2 runs: its line comes then, with "done"
            assert lines == []
            reaction(2, 1)
            assert len(lines) == 1 and "true L(LO)" in lines[0] and "robot: started, done" in lines[0]
    # trial 2's reaction never ends: its line is printed when a later one is, marked as still running
    m._report(m.outcomes[2])
    assert len(lines) == 3 and "robot: started (still running)" in lines[1] and "true D(LO)" in lines[2]


def test_stop_stack_also_stops_what_a_child_started_in_a_session_of_its_own():
    from dmp_recognition.ros import demo as ros_demo

    # like roslaunch: the parent starts a node with setsid and, on SIGINT, exits without stopping it
    code = (
        "import signal, subprocess, sys, time\n"
        "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'], start_new_session=True)\n"
        "signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n"
        "print('up', flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert parent.stdout.readline().strip() == "up"
    tree = ros_demo.process_tree(parent.pid)
    assert len(tree) == 1
    left = ros_demo.stop_stack([parent], grace=10.0)
    assert left == {} and parent.poll() is not None
    assert ros_demo.alive(tree) == {}  # the orphaned grandchild is gone too


def _start_demo(*args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("ROS_MASTER_URI", None)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dmp_recognition.cli.demo",
            "--model",
            str(ROOT / "test" / "data" / "model_reaching"),
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
        env=env,
    )


def _read_until(proc, predicate, timeout_s, seen):
    """Lines of ``proc`` until one satisfies ``predicate`` (reader thread: no blocking past the timeout)."""
    import queue
    import threading

    q = getattr(proc, "_lines", None)
    if q is None:
        q = proc._lines = queue.Queue()
        threading.Thread(target=lambda: [q.put(ln) for ln in proc.stdout] and q.put(None), daemon=True).start()
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            ln = q.get(timeout=1.0)
        except queue.Empty:
            continue
        if ln is None:
            return None
        seen.append(ln.rstrip("\n"))
        if predicate(seen[-1]):
            return seen[-1]
    return None


def _assert_stack_gone(proc, tree, seen, port):
    from dmp_recognition.ros import demo as ros_demo

    _read_until(proc, lambda ln: False, 90, seen)  # the rest of the output, until the demo's stdout closes
    proc.wait(60)
    out = "\n".join(seen)
    assert "demo stopped: roslaunch and roscore shut down" in out, out[-3000:]
    assert ros_demo.alive(tree) == {}, (ros_demo.alive(tree), out[-3000:])  # no node, master or roslaunch left
    with socket.socket() as s:
        s.settimeout(2.0)
        assert s.connect_ex(("127.0.0.1", port)) != 0  # the master's port is free
    return out


def test_sighup_stops_the_whole_simulated_stack():
    import signal

    from dmp_recognition.ros import demo as ros_demo

    proc = _start_demo("--trials", "24", "--rest", "2")
    seen: list = []
    try:
        first = _read_until(proc, lambda ln: ln.startswith("[ 1/24]"), 240, seen)
        assert first is not None, "\n".join(seen)[-3000:]
        port = int("\n".join(seen).split("ROS master: http://127.0.0.1:")[1].split()[0])
        tree = ros_demo.process_tree(proc.pid)
        names = {open(f"/proc/{p}/cmdline").read().replace("\0", " ") for p in tree}
        assert any("roslaunch" in n for n in names) and any("recognizer_node" in n for n in names), names
        proc.send_signal(signal.SIGHUP)
        out = _assert_stack_gone(proc, tree, seen, port)
        assert proc.returncode == 128 + signal.SIGHUP and "stopping (SIGHUP)" in out
        assert any(ln.startswith("summary: ") for ln in seen)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_hardware_path_prints_live_episodes_and_sigterm_stops_everything(tmp_path):
    import signal

    from dmp_recognition.ros import demo as ros_demo
    from dmp_recognition.ros.bridge_demo import reaching_test_folder

    folder = reaching_test_folder(2010, tmp_path)
    udp_port = free_port()
    proc = _start_demo("--source", f"udp://127.0.0.1:{udp_port}", "--framing", "astrobee", "--robot-backend", "mock")
    relay = None
    seen: list = []
    try:
        assert _read_until(proc, lambda ln: ln.startswith("following the recognizer's episodes"), 240, seen), "\n".join(
            seen
        )[-3000:]
        # the relay: the package's VZ4000 device simulator sending Astrobee datagrams, no trial events
        relay = subprocess.Popen(
            [
                sys.executable,
                str(ROOT / "scripts" / "vz4000_sim"),
                str(folder),
                "--mode",
                "udp",
                "--port",
                str(udp_port),
                "--limit",
                "3",
                "--rest",
                "3",
                "--loop",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=ROOT,
        )

        # live input carries host time stamps, so a trial near the threshold can go either way from run to run:
        # wait for two episodes and a decided one (the relay loops over 3 trials), not for a given trial's answer
        def decided_after_two(_line: str) -> bool:  # the line is already the last of ``seen``
            eps = [e for e in seen if e.startswith("[") and " episode " in e]
            return len(eps) >= 2 and any("-> decided" in e for e in eps)

        assert _read_until(proc, decided_after_two, 240, seen), "\n".join(seen)[-3000:]
        port = int("\n".join(seen).split("ROS master: http://127.0.0.1:")[1].split()[0])
        tree = ros_demo.process_tree(proc.pid)
        proc.send_signal(signal.SIGTERM)
        out = _assert_stack_gone(proc, tree, seen, port)
        assert proc.returncode == 0, out[-3000:]  # live input ends when the user stops it
        episodes = [ln for ln in seen if ln.startswith("[") and " episode " in ln]
        assert [e.split("]")[0] for e in episodes[:2]] == ["[ 1", "[ 2"], "\n".join(seen)[-3000:]
        assert all(any(v in e for v in ("-> decided", "-> no decision", "-> REJECTED")) for e in episodes), episodes
        decided = [e for e in episodes if "-> decided" in e]
        assert decided and all("% of the motion" in e and "robot:" in e for e in decided), episodes
        assert any(ln.startswith("summary: ") and "episodes" in ln and "decided" in ln for ln in seen), out
    finally:
        for p in (relay, proc):
            if p is not None and p.poll() is None:
                p.kill()


def test_the_default_is_the_shipped_deployed_recognizer_and_paper_mode_is_one_option_away(monkeypatch):
    from dmp_recognition.cli import demo
    from dmp_recognition.recognition.deployment import Deployment
    from dmp_recognition.ros import demo as ros_demo

    seen = {}
    monkeypatch.setattr(ros_demo, "run_demo", lambda **kw: seen.update(kw) or 0)
    assert demo.main([]) == 0
    conf = Deployment.load(ROOT / demo.DEPLOYED).node_parameters()
    assert seen["mode"] == conf["mode"] and seen["upsilon"] == conf["upsilon"]
    assert Path(seen["model"]).resolve() == Path(conf["model_path"]).resolve()
    assert demo.main(["--mode", "paper"]) == 0
    assert seen["mode"] == "paper" and seen["upsilon"] == 1.9 and seen["model"].endswith("test/data/model_reaching")
