"""Operator console UI, headless (textual's pilot) with the in-memory stack: keys drive the right services,
a stream of signals updates the bars, the command line works, a dead stack is shown and nothing hangs."""

from __future__ import annotations

import asyncio
import time

import pytest

from dmp_recognition.console.config import config_from_dict
from dmp_recognition.console.main import build_app, main, status_report
from dmp_recognition.console.recording import RecorderSettings
from dmp_recognition.testing.console_fake import FakeStackClient, marker_frame_message, signals_message

SIZE = (160, 48)
LABELS = [("R", "LO"), ("R", "RO"), ("D", "LO"), ("D", "RO")]


def make_app(tmp_path, **client_kw):
    cfg = config_from_dict(
        {
            "recording": {"folder": str(tmp_path / "trials")},
            "training": {"models_folder": str(tmp_path / "models")},
            "display": {"refresh_rate": 50.0},
        }
    )
    client = FakeStackClient(**client_kw)
    app = build_app(cfg, client, recorder_settings=RecorderSettings())
    return app, client


async def settle(pilot, pred, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        await pilot.pause(0.02)
    return pred()


def run(coro):
    return asyncio.run(coro)


KEY_CASES = [
    (["a"], [("arm", (True,))]),
    (["d"], [("arm", (False,))]),
    (["e"], [("estop", ())]),
    (["ctrl+e"], [("estop", ())]),
    (["r"], [("reset_estop", ())]),
    (["x"], [("reset_episode", ())]),
    (["u", "2", ".", "5", "enter"], [("set_threshold", (2.5,))]),
    (["a", "e", "r", "a"], [("arm", (True,)), ("estop", ()), ("reset_estop", ()), ("arm", (True,))]),
]


def test_keys_drive_the_right_services(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path)
        async with app.run_test(size=SIZE) as pilot:
            n = 0
            for keys, expected in KEY_CASES:
                for k in keys:
                    await pilot.press(k)
                want = n + len(expected)
                assert await settle(pilot, lambda want=want: len(client.calls) >= want), keys
                assert client.calls[n:] == expected, keys
                n += len(expected)
            # every answer reaches the event log
            assert await settle(pilot, lambda: sum("ms)" in e.text for e in app.state.entries_since(0)) >= n)
            assert await settle(pilot, lambda: "Upsilon 2.5" in app.panel_text("recognition"))

    run(scenario())


def test_estop_works_while_typing_and_keys_are_text_in_the_command_line(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("colon")
            for k in "arm":  # typed into the command line, not the arm key
                await pilot.press(k)
            assert client.calls == []
            await pilot.press("ctrl+e")  # priority binding: e-stop even while typing
            assert await settle(pilot, lambda: client.commands() == ["estop"])
            await pilot.press("enter")  # runs the typed "arm"
            assert await settle(pilot, lambda: client.commands() == ["estop", "arm"])
            box = app.query_one("#command")
            assert box.value == "" and not box.has_focus
            await pilot.press("l")
            assert box.has_focus and box.value == "load "
            await pilot.press("t", "e", "s", "t")
            assert box.value == "load test"
            box.value += "/data/model_reaching"
            await pilot.press("enter")
            assert await settle(pilot, lambda: client.commands()[-1:] == ["load_model"])
            assert client.calls[-1][1][0].endswith("test/data/model_reaching")
            assert await settle(pilot, lambda: "model_reaching" in app.panel_text("recognition"))

    run(scenario())


def test_a_stream_of_signals_updates_the_bars(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path)
        async with app.run_test(size=SIZE) as pilot:
            st = app.state
            names = [b for b, _ in LABELS], [o for _, o in LABELS]
            for k in range(30):  # one second at 30 Hz, the first hypothesis rising
                s0 = 0.25 + 0.02 * k
                sig = [s0] + [(1 - s0) / 3] * 3
                st.on_signals(signals_message(7, 1, *names, sig, elapsed=k / 30, frames=k + 1))
                st.on_marker_frame(marker_frame_message(k, {"wrist": (0.1, 0.2, 0.3), "LO": (0.4, 0.2, 1.1)}))
                await pilot.pause(1 / 30)
                if k == 5:
                    assert await settle(pilot, lambda: app.shown_bars and app.shown_bars[0][1] == pytest.approx(0.35))
            assert await settle(pilot, lambda: app.shown_bars and app.shown_bars[0][1] == pytest.approx(0.83))
            assert [label for label, _ in app.shown_bars] == ["R/LO", "R/RO", "D/LO", "D/RO"]
            text = app.panel_text("recognition")
            assert "Episode 7 OBSERVING" in text and "0.830" in text and "0.057" in text
            bar_rows = [line for line in text.splitlines() if "R/LO" in line or "D/RO" in line]
            assert bar_rows[0].count("█") > 3 * bar_rows[1].count("█") > 0
            assert "2/2 markers" in app.panel_text("mocap")
            # the episode ends: bars stay, marked as those of the ended episode
            st.on_signals(signals_message(7, 0))
            assert await settle(pilot, lambda: "last signals of episode 7" in app.panel_text("recognition"))
            assert app.redraws > 10

    run(scenario())


def test_stack_down_is_shown_and_commands_fail_at_once(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path, stack_up=False)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.1)
            assert "NOT REACHABLE" in app.panel_text("status", width=200)
            assert "ROS master not reachable" in app.panel_text("recognition")
            await pilot.press("a")
            assert await settle(
                pilot,
                lambda: any("arm FAILED" in e.text and "not running" in e.text for e in app.state.entries_since(0)),
            )
            app.state.set_master("fake://", True)
            app.state.set_node("recognizer", "dead", "registered at http://x/ but connection refused")
            assert await settle(pilot, lambda: "died" in app.panel_text("recognition"))
            assert "DEAD" in app.panel_text("status", width=200)

    run(scenario())


def test_a_hung_service_leaves_the_ui_responsive(tmp_path):
    async def scenario():
        # the hung call times out after 4 s; a UI that waited for it would take >= 4 s for the two keys
        app, client = make_app(tmp_path, hang={"reset_episode"}, timeout_s=4.0)
        async with app.run_test(size=SIZE) as pilot:
            t0 = time.monotonic()
            await pilot.press("x")
            await pilot.press("e")
            assert time.monotonic() - t0 < 3.0
            assert await settle(pilot, lambda: client.commands() == ["reset_episode", "estop"])
            assert await settle(
                pilot, lambda: any("episode reset FAILED: no answer" in e.text for e in app.state.entries_since(0)), 8.0
            )
        client.stop()

    run(scenario())


def test_selection_keys_help_and_quit(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("b")
            await pilot.press("o")
            sel = app.state.snapshot().selection
            assert (sel.behaviour, sel.object) == ("D", "RO")
            assert await settle(pilot, lambda: "D on RO" in app.panel_text("workflow", width=200))
            await pilot.press("question_mark")
            assert await settle(pilot, lambda: any(e.source == "help" for e in app.state.entries_since(0)))
            await pilot.press("q")
            await pilot.pause(0.1)
        assert app.return_code == 0 or app.return_code is None
        assert client.calls == []

    run(scenario())


def test_simulated_stack_fills_every_panel(tmp_path):
    async def scenario():
        app, client = make_app(tmp_path, simulate=True)
        async with app.run_test(size=SIZE) as pilot:
            assert await settle(pilot, lambda: app.state.snapshot().mocap.frames > 10)
            assert await settle(
                pilot,
                lambda: "Rate" in app.panel_text("mocap") and "ARMED" in app.panel_text("robot") and app.shown_bars,
                6.0,
            )
            app.simulate_key("e")  # pilot.press would wait for an idle CPU, which a 30 Hz stream never gives
            assert await settle(pilot, lambda: "LATCHED" in app.panel_text("robot"))
        client.stop()

    run(scenario())


def test_status_mode_and_cli_errors(tmp_path, capsys):
    cfg = config_from_dict({"recording": {"folder": str(tmp_path / "trials")}})
    code, text = status_report(cfg, 0.3, FakeStackClient(simulate=True))
    assert code == 0 and "Mocap input" in text and "Recognition" in text and "Robot" in text
    code, text = status_report(cfg, 0.0, FakeStackClient(stack_up=False))
    assert code == 1 and "NOT REACHABLE" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text("ros: {nope: 1}\n")
    assert main(["--config", str(bad)]) == 2
    assert "unknown key" in capsys.readouterr().err
    assert main(["--fake", "--status", "0.2", "--folder", str(tmp_path / "t")]) == 0
    assert "Recording / training" in capsys.readouterr().out


@pytest.mark.training
def test_train_from_the_ui_shows_progress_and_switches_the_recognizer(tmp_path):
    """``t`` + Enter inside the running app: TrainingJob starts its child process despite textual's captured
    stderr, the library's progress reaches the workflow panel, the model loads, ~load_model gets its path."""
    from dmp_recognition.datasets.trials import write_trials
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.testing.synthetic import synthetic_trials

    epochs = 40
    folder = tmp_path / "trials"
    write_trials(folder, synthetic_trials(n_per_class=2, split="train"))
    cfg = config_from_dict(
        {
            "recording": {"folder": str(folder)},
            "training": {
                "models_folder": str(tmp_path / "models"),
                "max_epochs": epochs,
                "hidden": [8],
                "deploy": False,
            },
            "display": {"refresh_rate": 50.0},
        }
    )
    client = FakeStackClient()
    app = build_app(cfg, client, recorder_settings=RecorderSettings())

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("t")
            assert app.query_one("#command").value == "train"
            await pilot.press("enter")
            job = app.dispatcher.trainer
            assert job is not None and job.error == "", app.state.entries_since(0)
            seen = set()
            deadline = time.monotonic() + 120
            while job.running and time.monotonic() < deadline:
                seen.add(app.state.snapshot().training.phase)
                await pilot.pause(0.05)
            assert job.outcome == "done", job.error
            assert seen & {"starting", "running"}
            total = 3 * epochs  # three behaviours x epochs: the library's own progress bar
            assert job.progress == (total, total)
            tr = app.state.snapshot().training
            assert tr.phase == "done" and tr.progress == 1.0 and tr.model_path == job.model_path
            assert await settle(pilot, lambda: "DONE" in app.panel_text("workflow", width=220))
            lib = BehaviourLibrary.load(job.model_path)
            assert sorted(lib.behaviours_) == ["D", "L", "R"] and lib.dim_ == 3 and job.summary["trials"] == 12
            assert await settle(pilot, lambda: client.commands() == ["load_model"])
            assert client.calls[0][1] == (job.model_path,)
            assert await settle(pilot, lambda: app.state.snapshot().recognition.model == job.model_path)
            return job

    job = run(scenario())
    assert job.model_path.startswith(str(tmp_path / "models"))
    assert (tmp_path / "models").is_dir() and job.log_path.endswith(".log")


def test_a_stack_at_rest_costs_about_one_redraw_a_second(tmp_path):
    """Frames, IDLE signals, joint states and diagnostics keep coming at rest; nothing shown changes beyond noise,
    so the panels are only redrawn by the 1 s age timer (a load on the machine can only lower the count)."""

    async def scenario():
        app, client = make_app(tmp_path, simulate=True, idle=True)
        async with app.run_test(size=SIZE) as pilot:
            assert await settle(pilot, lambda: app.state.snapshot().mocap.frames > 30)
            r0, t0 = app.redraws, time.monotonic()
            await pilot.pause(3.0)
            per_s = (app.redraws - r0) / (time.monotonic() - t0)
            assert per_s <= 2.5, per_s
            frames = app.state.snapshot().mocap.frames

            def shown() -> int:
                return int(app.panel_text("mocap").split("Frames")[1].split()[0])

            assert await settle(pilot, lambda: shown() >= frames, 3.0)  # the periodic redraw shows current data

    run(scenario())


def test_master_restart_leaves_no_stale_ok_lines():
    from dmp_recognition.console.render import render_plain
    from dmp_recognition.console.state import ConsoleState

    def wait_for(pred, timeout_s=20.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred(state.snapshot()):
                return True
            time.sleep(0.05)
        return False

    state = ConsoleState(diagnostics_timeout=2.0)
    client = FakeStackClient(simulate=True, idle=True)
    client.start(state)
    try:
        assert wait_for(
            lambda s: (s.mocap.input_level, s.mocap.driver_level, s.robot.safety_level) == ("OK", "OK", "OK")
        ), "the simulated stack sent no diagnostics"
        client.master_down()
        snap = state.snapshot()
        assert (snap.mocap.input_level, snap.mocap.driver_level, snap.robot.safety_level) == ("STALE",) * 3
        client.master_up(nodes_running=False)  # a bare master restart: the nodes are gone
        time.sleep(2.5)  # longer than the diagnostics timeout
        snap = state.snapshot()
        text = render_plain(snap)
        assert snap.link.master == "up" and all(n.state == "missing" for n in snap.link.nodes.values())
        assert (snap.mocap.input_level, snap.mocap.driver_level, snap.robot.safety_level) == ("STALE",) * 3
        import re

        health = [ln for ln in text.splitlines() if re.match(r"\s*(Input|Driver|Safety)\s", ln)]
        assert len(health) == 3 and all(re.match(r"\s*\w+\s+STALE ", ln) for ln in health), text
        client.master_up(nodes_running=True)  # the stack restarted with the master: fresh statuses
        assert wait_for(lambda s: s.mocap.input_level == "OK" and s.robot.safety_level == "OK")
    finally:
        client.stop()
