"""Operator console: command parsing and dispatch to the stack client (fake), call timeouts, health probes,
configuration."""

from __future__ import annotations

import threading
import time
import xmlrpc.server

import pytest

from dmp_recognition.console.client import CallFailed, call_in_thread
from dmp_recognition.console.commands import COMMANDS, CommandError, Dispatcher, parse_command, parse_threshold
from dmp_recognition.console.config import (
    ConsoleConfig,
    ConsoleConfigError,
    config_from_dict,
    load_config,
    recording_source,
)
from dmp_recognition.console.health import GraphProbe, HealthMonitor
from dmp_recognition.console.recording import RecorderSettings
from dmp_recognition.console.state import ConsoleState
from dmp_recognition.testing.console_fake import FakeStackClient

MODEL = "test/data/model_reaching"


def wait_until(pred, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def make(tmp_path, **client_kw):
    cfg = config_from_dict(
        {"recording": {"folder": str(tmp_path / "trials")}, "training": {"models_folder": str(tmp_path / "models")}}
    )
    client = FakeStackClient(**client_kw)
    state = ConsoleState()
    client.start(state)
    d = Dispatcher(client, state, cfg, recorder_settings=RecorderSettings())
    return client, state, d


def texts(state, level=None):
    return [e.text for e in state.entries_since(0) if level is None or e.level == level]


@pytest.mark.parametrize(
    "line, command, args",
    [
        ("arm", "arm", (True,)),
        ("disarm", "disarm", (False,)),
        ("estop", "estop", ()),
        ("e-stop", "estop", ()),
        ("reset", "reset_estop", ()),
        ("episode", "reset_episode", ()),
        ("reset-episode", "reset_episode", ()),
        ("upsilon 2.5", "set_threshold", (2.5,)),
        ("threshold inf", "set_threshold", (float("inf"),)),
    ],
)
def test_commands_call_the_right_service(tmp_path, line, command, args):
    client, state, d = make(tmp_path)
    assert d.execute(line)
    assert client.calls == [(command.replace("disarm", "arm"), args)]
    assert wait_until(lambda: any("(" in t and "ms)" in t for t in texts(state, "ok")))


def test_load_resolves_a_local_model_folder(tmp_path):
    client, state, d = make(tmp_path)
    assert d.execute(f"load {MODEL}")
    ((cmd, (path,)),) = client.calls
    assert cmd == "load_model" and path.endswith(MODEL) and path.startswith("/")
    assert wait_until(lambda: state.snapshot().recognition.model == path)
    assert state.snapshot().recognition.behaviours == ["R", "D", "L"]
    # a folder that does not exist here is sent as typed, with a warning
    d.execute("load /nowhere/model")
    assert client.calls[-1] == ("load_model", ("/nowhere/model",))
    assert any("holds no model here" in t for t in texts(state, "warn"))


def test_threshold_shown_only_when_applied(tmp_path):
    client, state, d = make(tmp_path, responses={"set_threshold": (True, "applies at episode end", {"applied": False})})
    d.execute("upsilon 3")
    assert wait_until(lambda: any("Upsilon 3: applies" in t for t in texts(state, "ok")))
    assert state.snapshot().recognition.threshold is None
    client.responses["set_threshold"] = (True, "now", {"applied": True})
    d.execute("upsilon 3")
    assert wait_until(lambda: state.snapshot().recognition.threshold == 3.0)


@pytest.mark.parametrize(
    "line, message",
    [
        ("", "empty command"),
        ("fly", "unknown command"),
        ("upsilon", "usage"),
        ("upsilon 0.5", ">= 1"),
        ("upsilon abc", "number"),
        ("upsilon nan", ">= 1"),
        ("arm now", "no arguments"),
        ("load", "usage"),
        ("record R", "usage"),
        ("train --epochs", "needs a value"),
        ("train --epochs -3", "positive"),
        ("train --split x", "--split"),
        ("train --fast", "unknown option"),
        ("cancel", "nothing to cancel"),
        ('load "a', "cannot parse"),
        ("help fly", "unknown command"),
    ],
)
def test_bad_command_lines_are_rejected_with_a_message(tmp_path, line, message):
    client, state, d = make(tmp_path)
    assert not d.execute(line)
    assert client.calls == []
    assert any(message in t for t in texts(state, "error")), texts(state)


def test_failed_service_and_stack_down_are_reported(tmp_path):
    client, state, d = make(tmp_path, responses={"arm": (False, "cannot arm: e-stop latched", {})})
    d.execute("arm")
    assert wait_until(lambda: any("arm FAILED: cannot arm: e-stop latched" in t for t in texts(state, "error")))
    client, state, d = make(tmp_path, stack_up=False)
    d.execute("estop")
    assert any("E-STOP requested" in t for t in texts(state))
    assert wait_until(lambda: any("e-stop FAILED" in t and "not available" in t for t in texts(state, "error")))


def test_a_hung_service_never_blocks_other_commands(tmp_path):
    client, state, d = make(tmp_path, hang={"reset_episode"}, timeout_s=2.0)
    t0 = time.monotonic()
    d.execute("episode")
    d.execute("estop")  # not queued behind the hung call
    assert time.monotonic() - t0 < 1.0  # well below the call's 2 s timeout, however loaded the machine
    assert wait_until(lambda: any("e-stop:" in t for t in texts(state, "ok")), 1.5)
    assert wait_until(lambda: any("episode reset FAILED: no answer" in t for t in texts(state, "error")), 5.0)
    client.stop()


def test_call_in_thread_outcomes():
    ok = call_in_thread(lambda: (True, "fine", {"x": 1}), "/s", 1.0).result(1.0)
    assert ok.ok and ok.message == "fine" and ok.data == {"x": 1} and ok.service == "/s"

    def refuse():
        raise CallFailed("service /s is not available")

    assert call_in_thread(refuse, "/s", 1.0).result(1.0).message == "service /s is not available"

    def crash():
        raise KeyError("boom")

    r = call_in_thread(crash, "/s", 1.0).result(1.0)
    assert not r.ok and "KeyError" in r.message
    gate = threading.Event()
    r = call_in_thread(lambda: (gate.wait(), "late", {})[1:], "/s", 0.1).result(1.0)
    gate.set()
    assert not r.ok and "no answer from /s within 0.1 s" in r.message


def test_an_unexpected_failure_is_logged_not_raised(tmp_path):
    def broken(*_args):
        raise OSError("disk full")

    client, state, d = make(tmp_path)
    d.recorder_factory = broken
    assert not d.execute("record R LO")
    assert any("'record R LO' failed: OSError: disk full" in t for t in texts(state, "error"))


def test_help_lists_every_command(tmp_path):
    _client, state, d = make(tmp_path)
    d.execute("help")
    lines = texts(state)
    for spec in COMMANDS:
        assert any(line.startswith(spec.usage) for line in lines), spec.name


def test_parse_helpers():
    assert parse_command("  Threshold  2 ") == ("upsilon", ["2"])
    assert parse_command('load "/a b/c"') == ("load", ["/a b/c"])
    assert parse_threshold("inf") == float("inf")
    with pytest.raises(CommandError):
        parse_threshold("0.99")


class FakeJob:
    """Recorder / training job stand-in: records its arguments, finishes when told."""

    def __init__(self, *args, outcome="done", model_path="/tmp/model", fail_start=None):
        self.args, self.outcome, self.model_path, self.fail_start = args, outcome, model_path, fail_start
        self.running = False
        self.cancelled = False

    def start(self):
        if self.fail_start is not None:
            raise self.fail_start
        self.running = True
        return self

    def cancel(self):
        self.cancelled, self.running = True, False

    def finish(self):
        self.running = False
        self.args[-1](self)


def test_record_and_train_dispatch(tmp_path):
    from dmp_recognition.console.training import TrainingError

    jobs = []

    def recorder(*args):
        jobs.append(FakeJob(*args))
        return jobs[-1]

    def trainer(*args):
        jobs.append(FakeJob(*args, model_path=str(tmp_path / "m")))
        return jobs[-1]

    client = FakeStackClient()
    state = ConsoleState()
    client.start(state)
    cfg = config_from_dict(
        {
            "recording": {"folder": str(tmp_path / "trials")},
            "training": {"models_folder": str(tmp_path / "models"), "max_epochs": 50},
        }
    )
    d = Dispatcher(
        client,
        state,
        cfg,
        recorder_factory=recorder,
        trainer_factory=trainer,
        recorder_settings=RecorderSettings(objects=["LO", "RO"]),
    )
    assert d.execute("record L RO")
    settings, folder, behaviour, obj, _state, _done = jobs[0].args
    assert (folder, behaviour, obj) == (tmp_path / "trials", "L", "RO") and settings.objects == ["LO", "RO"]
    assert not d.execute("record")  # one recording at a time
    assert any("already running" in t for t in texts(state, "error"))
    assert d.execute("cancel") and jobs[0].cancelled
    assert d.execute("folder " + str(tmp_path / "other"))
    d.execute("select D LO")
    d.execute("record")
    assert jobs[1].args[1:4] == (tmp_path / "other", "D", "LO")
    d.execute("train --epochs 7 --split all")
    folder, out, tsettings, _state, _done = jobs[2].args
    assert folder == tmp_path / "other" and out.parent == tmp_path / "models"
    assert tsettings.max_epochs == 7 and tsettings.split == "all"
    jobs[2].finish()  # success -> the recognizer loads the new model
    assert client.calls[-1] == ("load_model", (str(tmp_path / "m"),))
    d.execute("train --no-switch")
    n = len(client.calls)
    jobs[3].finish()
    assert len(client.calls) == n and any("--no-switch" in t for t in texts(state))
    # a start failure is shown, not raised
    d.trainer_factory = lambda *a: FakeJob(*a, fail_start=TrainingError("no labelled trials"))
    assert not d.execute("train")
    assert any("cannot train: no labelled trials" in t for t in texts(state, "error"))
    assert state.snapshot().training.phase == "failed"


# ---------------------------------------------------------------------------------------------------- health
class _XmlRpc:
    """A tiny XML-RPC server on 127.0.0.1:0 in a thread."""

    def __init__(self, functions: dict):
        self.server = xmlrpc.server.SimpleXMLRPCServer(("127.0.0.1", 0), logRequests=False, allow_none=True)
        for name, fn in functions.items():
            self.server.register_function(fn, name)
        self.uri = f"http://127.0.0.1:{self.server.server_address[1]}/"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def test_graph_probe_master_nodes_and_timeouts():
    node = _XmlRpc({"getPid": lambda caller: [1, "", 4242]})
    dead = _XmlRpc({})
    dead_uri = dead.uri
    dead.close()
    gate = threading.Event()
    slow = _XmlRpc({"getPid": lambda caller: (gate.wait(2.0), [1, "", 1])[1]})
    nodes = {"/recognizer": node.uri, "/dead": dead_uri, "/slow": slow.uri}
    master = _XmlRpc(
        {
            "getPid": lambda caller: [1, "", 77],
            "lookupNode": lambda caller, name: [1, "", nodes[name]] if name in nodes else [-1, "unknown", ""],
            "getParam": lambda caller, key: [1, "", 0.4] if key == "/recognizer/x" else [-1, "no", 0],
        }
    )
    try:
        probe = GraphProbe(master.uri, timeout_s=0.3)
        assert probe.master_pid() == 77
        assert probe.node_state("/recognizer")[0] == "up"
        assert probe.node_state("/icub_controller") == ("missing", "not registered with the master")
        state, detail = probe.node_state("/dead")
        assert state == "dead" and "connection refused" in detail
        t0 = time.monotonic()
        state, detail = probe.node_state("/slow")
        assert state == "dead" and "timed out" in detail and time.monotonic() - t0 < 3.0  # /slow never answers
        assert probe.get_param("/recognizer/x") == 0.4 and probe.get_param("/nope") is None
        st = ConsoleState()
        mon = HealthMonitor(probe, st, {"recognizer": "/recognizer", "controller": "/icub_controller"})
        ups = []
        mon.on_node_up = lambda role, name: ups.append(role)
        mon.check_once()
        snap = st.snapshot()
        assert snap.link.master == "up" and snap.link.nodes["recognizer"].state == "up"
        assert snap.link.nodes["controller"].state == "missing" and ups == ["recognizer"]
    finally:
        gate.set()
        for s in (node, slow, master):
            s.close()
    # master gone: down within the timeout, nodes unknown; a new master (other pid) triggers a resubscription
    t0 = time.monotonic()
    mon.check_once()
    assert time.monotonic() - t0 < 3.0  # bounded by the probe's 0.3 s timeouts, not hanging
    assert st.snapshot().link.master == "down"
    assert any("lost" in e.text for e in st.entries_since(0))
    restarted = []
    master2 = _XmlRpc({"getPid": lambda caller: [1, "", 78], "lookupNode": lambda caller, name: [-1, "unknown", ""]})
    try:
        mon.probe = GraphProbe(master2.uri, timeout_s=0.3)
        mon.on_master_restart = lambda: restarted.append(True)
        mon.check_once()
        assert restarted == [True] and st.snapshot().link.master == "up"
    finally:
        master2.close()


# ---------------------------------------------------------------------------------------------------- config
def test_shipped_configuration_loads_and_resolves_the_recording_source():
    cfg = load_config()
    assert isinstance(cfg, ConsoleConfig)
    assert cfg.ros.recognizer("signals") == "/recognizer/signals"
    assert cfg.ros.controller("arm") == "/icub_controller/arm"
    src = recording_source(cfg.recording)  # from config/vz4000.yaml
    assert src.wrist == "wrist" and src.objects == ["LO", "RO"] and src.channel == "VZ4000_FRAMES"
    cfg2 = load_config(
        overrides={"recording": {"channel": "X", "wrist": "hand", "objects": ["A"], "lcm_url": "memq://"}}
    )
    src = recording_source(cfg2.recording)
    assert (src.channel, src.wrist, src.objects, src.lcm_url) == ("X", "hand", ["A"], "memq://")


def test_recording_source_prefers_config_then_recognizer_then_driver(tmp_path):
    rec = config_from_dict({}).recording
    found = {"lcm_url": "udpm://239.255.76.67:24001?ttl=0", "channel": "FRAMES2", "wrist": None, "objects": None}
    src = recording_source(rec, found)
    assert (src.lcm_url, src.channel, src.wrist, src.objects) == (found["lcm_url"], "FRAMES2", "wrist", ["LO", "RO"])
    rec.lcm_url = "memq://"
    assert recording_source(rec, found).lcm_url == "memq://"
    # the dispatcher resolves the source at each recording from what the state learnt about the recognizer
    client = FakeStackClient()
    state = ConsoleState()
    client.start(state)
    cfg = config_from_dict({"recording": {"folder": str(tmp_path)}})
    seen = []

    def recorder(settings, *args):
        seen.append(settings)
        return FakeJob(settings, *args)

    d = Dispatcher(client, state, cfg, recorder_factory=recorder)
    state.set_recognizer_params(
        {
            "input": {"lcm_url": found["lcm_url"], "channel": "FRAMES2"},
            "markers": {"wrist": "hand", "objects": {"LO": "lo_marker", "RO": "ro_marker"}},
        }
    )
    assert d.execute("record R lo_marker")
    s = seen[-1]
    assert (s.lcm_url, s.channel, s.wrist, s.objects) == (
        found["lcm_url"],
        "FRAMES2",
        "hand",
        ["lo_marker", "ro_marker"],
    )
    assert found["lcm_url"] in state.snapshot().recording.source
    assert any("recognizer input: LCM" in e.text for e in state.entries_since(0))


@pytest.mark.parametrize(
    "data, message",
    [
        ({"rox": {}}, "^rox: unknown key"),
        ({"ros": {"node": "x"}}, "^ros.node: unknown key"),
        ({"ros": {"service_timeout": -1}}, "^ros.service_timeout: .*greater than 0"),
        ({"ros": {"service_timeout": "fast"}}, "^ros.service_timeout: must be a number"),
        ({"ros": {"recognizer_node": "recognizer"}}, "^ros.recognizer_node: must be a global ROS name"),
        ({"display": {"log_lines": 1.5}}, "^display.log_lines: must be a whole number"),
        ({"recording": {"split": "val"}}, "^recording.split: .*'train', 'validation' or 'test'"),
        ({"training": {"split": None}}, "^training.split: "),
        ({"training": {"hidden": [0]}}, "^training.hidden.0: .*greater than 0"),
        ({"recording": {"keep_raw_log": "yes"}}, "^recording.keep_raw_log: must be true or false"),
        ({"recording": {"velocity_window": 1}}, "^recording.velocity_window: .*greater than or equal to 2"),
        ({"ros": {"health_timeout": 2.0}}, "^ros.health_timeout: must be shorter"),
        ({"recording": {"split_fractions": [0.5, 0.5, 0.5]}}, "^recording.split_fractions: must sum to 1"),
        ({"display": {"refresh_rate": float("nan")}}, "^display.refresh_rate: "),
        ({"source_path": "/x"}, "^source_path: unknown key"),
        ({"recording": {"objects": []}}, None),
    ],
)
def test_configuration_errors(data, message):
    if message is None:  # an empty object list is only an error when the recording source is resolved
        with pytest.raises(ConsoleConfigError, match="no object markers"):
            recording_source(config_from_dict(data).recording)
        return
    with pytest.raises(ConsoleConfigError, match=message):
        config_from_dict(data)


def test_configuration_file_errors(tmp_path):
    with pytest.raises(ConsoleConfigError, match="no such file"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("ros: [1, 2\n")
    with pytest.raises(ConsoleConfigError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("ros: {nope: 1}\n")
    with pytest.raises(ConsoleConfigError, match=f"{bad}: ros.nope: unknown key"):
        load_config(bad)


def test_record_refuses_unknown_labels_warns_on_duplicates_and_undo_deletes(tmp_path):
    import numpy as np

    from dmp_recognition.console.recording import append_trial
    from dmp_recognition.console.render import render_plain
    from dmp_recognition.datasets.trials import Trial, read_trials

    folder = tmp_path / "trials"

    def recorder(settings, folder_, behaviour, obj, _state, on_done):
        job = FakeJob(settings, folder_, behaviour, obj, _state, on_done)
        t = np.arange(20) / 30.0
        hand = np.zeros((20, 3)) + t[:, None] + (0.1 if behaviour == "X" else 0.0)
        trial = Trial(
            t=t,
            hand=hand,
            objects={o: np.ones(3) for o in ("LO", "RO")},
            behaviour=behaviour,
            object=obj,
            split="train",
        )
        job.trial_id, _ = append_trial(folder_, trial, 30.0, ["LO", "RO"])  # the same motion per label
        jobs.append(job)
        return job

    jobs = []
    client, state = FakeStackClient(), ConsoleState()
    client.start(state)
    state.set_model_shown("m", ["R", "D", "L"])
    cfg = config_from_dict({"recording": {"folder": str(folder), "min_per_class": 4}})
    d = Dispatcher(
        client, state, cfg, recorder_factory=recorder, recorder_settings=RecorderSettings(objects=["LO", "RO"])
    )
    assert not d.execute("record X LO") and not jobs  # not in the model: refused, with the way out
    assert any("not in the loaded model (R, D, L)" in t and "record X LO --new" in t for t in texts(state, "error"))
    assert not d.execute("record R TABLE") and not jobs  # no marker for that object
    assert any("object 'TABLE' has no marker" in t for t in texts(state, "error"))
    assert d.execute("record X LO --new") and len(jobs) == 1
    jobs[0].finish()
    assert d.execute("record R LO")
    jobs[1].finish()
    assert not any("duplicate" in t for t in texts(state, "warn"))
    assert d.execute("record R LO")
    jobs[2].finish()  # byte for byte the previous R(LO): warned
    assert any(f"trial {jobs[2].trial_id} is a duplicate of {jobs[1].trial_id}" in t for t in texts(state, "warn"))
    snap = state.snapshot()
    assert snap.recording.counts == {("X", "LO"): 1, ("R", "LO"): 2} and snap.recording.min_per_class == 4
    panel = render_plain(snap)
    assert "R/LO 2" in panel and "X/LO 1" in panel and "recommended >= 4 each" in panel
    assert d.execute("undo") and d.execute("delete-last")  # the duplicate, then the R(LO) before it
    assert [t.trial_id for t in read_trials(folder).trials] == [jobs[0].trial_id]
    assert state.snapshot().recording.counts == {("X", "LO"): 1}
    assert any(f"deleted trial {jobs[1].trial_id}" in t for t in texts(state, "ok"))
    assert d.execute("undo") and not d.execute("undo")
    assert any("no recording made since the console started to delete" in t for t in texts(state, "error"))


def test_operator_console_script_exits_2_with_one_line_naming_the_key(tmp_path):
    import subprocess
    import sys

    from dmp_recognition.paths import package_root

    bad = tmp_path / "console.yaml"
    bad.write_text("recording:\n  keep_raw_log: 'no'\n")
    script = package_root() / "scripts" / "operator_console"
    for args in (["--config", str(bad)], ["--refresh", "-5", "--status", "0"]):
        proc = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("operator_console: error: "), proc.stderr
        assert ("recording.keep_raw_log: must be true or false" in lines[0]) or ("display.refresh_rate" in lines[0])


def test_shipped_console_yaml_carries_no_values_only_documented_defaults():
    from dataclasses import fields

    from dmp_recognition import schema

    cfg = load_config()
    assert schema.to_dict(cfg) == {**schema.to_dict(config_from_dict({})), "source_path": cfg.source_path}
    text = (cfg.source_path and open(cfg.source_path, encoding="utf-8").read()) or ""
    for section in ("ros", "display", "episodes", "recording", "training"):
        for f in fields(type(getattr(cfg, section))):
            assert f"#   {f.name}:" in text, f"{section}.{f.name} is not documented in config/console.yaml"
