"""The demo on simulated hardware (``make demo``): start a ROS master on a free port and ``demo.launch``
(device simulator -> VZ4000 driver -> LCM -> recognizer -> mock iCub), follow every streamed trial, print
the true and the decided action, the decision time and % of the motion, and the robot's reaction, then the
summary, and shut everything down.

Ground truth comes from the simulator's LCM side channel (``sim_trial_event_t``: which trial starts and
ends, with its label); decisions from ``/recognizer/decision``; the robot's reaction from
``/icub_controller/events``. The % of the motion uses the offline trimmed motion of the streamed trial
(0.05 m/s, as in the evaluation): (decision time in the trial - trimmed onset) / trimmed duration.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SIM_CHANNEL = "VZ4000_SIM_TRIALS"
REPORT_DELAY_S = 3.0  # after the last trial, wait this long for its reaction events before the summary


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (bound to port 0 and read back)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class TrialOutcome:
    """What happened during one streamed trial."""

    index: int
    trial_id: str
    true: tuple
    start_host: float
    start_device: float = math.nan
    decision: tuple | None = None
    latency: float = math.nan
    decision_host: float = math.nan
    fraction: float = math.nan
    reaction: list = field(default_factory=list)
    ended: bool = False
    episode: int = -1
    reported: bool = False
    rejected: bool = False  # the recognizer said "no known action" (during the motion or at its end)

    @property
    def correct(self) -> bool:
        """True when the first decision equals the label."""
        return self.decision is not None and tuple(self.decision) == tuple(self.true)


class DemoMonitor:
    """Collects simulator events, decisions and reaction events into :class:`TrialOutcome` s (thread-safe)."""

    def __init__(self, trials_by_id: dict, speed: float = 1.0, printer=print) -> None:
        self.trials_by_id = trials_by_id
        self.speed = float(speed)
        self.print = printer
        self.lock = threading.Lock()
        self.outcomes: list[TrialOutcome] = []
        self.done = threading.Event()
        self.num_trials = 0
        self._device_time: dict = {}  # bridged frame stamp (host receive time, us) -> device time (s)
        self._stamps: list = []

    def _motion(self, trial_id: str) -> tuple[float, float] | None:
        from dmp_recognition import preprocessing as pp

        tr = self.trials_by_id.get(trial_id)
        if tr is None:
            return None
        a, b = pp.trim_by_speed(tr.t, tr.hand)
        return float(tr.t[a] - tr.t[0]), float(tr.t[b - 1] - tr.t[a])

    def on_sim_event(self, ev) -> None:
        """Simulator side channel: ``start`` / ``end`` of a trial, ``done``.

        A trial's line is printed when the next trial starts (its reaction has had the rest between trials to
        complete), the last one shortly after ``done``.
        """
        with self.lock:
            self.num_trials = ev.num_trials
            previous = self.outcomes[-1] if self.outcomes else None
            if ev.event == "start":
                self.outcomes.append(TrialOutcome(ev.trial_index, ev.trial_id, (ev.behaviour, ev.object),
                                                  ev.utime * 1e-6, ev.device_time))
            elif ev.event == "end" and previous is not None:
                previous.ended = True
        if ev.event == "start" and previous is not None:
            self._report(previous)
        elif ev.event == "done":
            last = self.outcomes[-1] if self.outcomes else None

            def finish() -> None:
                if last is not None:
                    self._report(last)
                self.done.set()

            threading.Timer(REPORT_DELAY_S, finish).start()

    def on_frame(self, msg) -> None:
        """``/recognizer/marker_frames``: remember each frame's device time by its stamp."""
        key = int(round(msg.header.stamp.to_sec() * 1e6))
        with self.lock:
            self._device_time[key] = msg.device_time
            self._stamps.append(key)
            if len(self._stamps) > 2000:
                self._device_time.pop(self._stamps.pop(0), None)

    def on_decision(self, msg) -> None:
        """``/recognizer/decision``: the first decision during a trial is that trial's."""
        with self.lock:
            if not self.outcomes or self.outcomes[-1].decision is not None:
                return
            cur = self.outcomes[-1]
            cur.decision = (msg.behaviour, msg.object)
            cur.episode = int(msg.episode)
            cur.latency = float(msg.latency)
            cur.decision_host = msg.header.stamp.to_sec()

    def on_signals(self, msg) -> None:
        """``/recognizer/signals``: a REJECTED state marks the trial of that episode (or the current one)."""
        from dmp_recognition.msg import RecognitionSignals

        if msg.state != RecognitionSignals.REJECTED:
            return
        with self.lock:
            owner = next((o for o in reversed(self.outcomes) if o.episode == msg.episode), None)
            if owner is None and self.outcomes:
                owner = self.outcomes[-1]
            if owner is not None:
                owner.rejected = True

    def on_reaction(self, msg) -> None:
        """``/icub_controller/events``: reaction started / steps / done / refused."""
        names = {0: "started", 1: "step", 2: "done", 3: "refused", 4: "preempted", 5: "aborted"}
        text = names.get(msg.kind, str(msg.kind)) + (f" {msg.step}" if msg.step else "")
        if msg.reason:
            text += f" ({msg.reason})"
        with self.lock:
            # the reaction belongs to the trial whose decision (same recognizer episode) started it
            owner = next((o for o in reversed(self.outcomes) if o.episode == msg.episode), None)
            if owner is None and self.outcomes:
                owner = self.outcomes[-1]
            if owner is not None:
                owner.reaction.append(text)

    def _fill_fraction(self, o: TrialOutcome) -> None:
        """% of the motion at the decision, from the deciding frame's device time (immune to start-up delays of
        the stream); from host times scaled by the playback speed only when that frame was not seen."""
        motion = self._motion(o.trial_id)
        if o.decision is None or motion is None or motion[1] <= 0:
            return
        with self.lock:
            dev = self._device_time.get(int(round(o.decision_host * 1e6)), math.nan)
        if math.isfinite(dev) and math.isfinite(o.start_device):
            t_in_trial = dev - o.start_device
        else:
            t_in_trial = (o.decision_host - o.start_host) * self.speed
        o.fraction = max(0.0, (t_in_trial - motion[0]) / motion[1])

    def _report(self, o: TrialOutcome) -> None:
        if o.reported:
            return
        o.reported = True
        self._fill_fraction(o)
        true = f"{o.true[0]}({o.true[1]})"
        if o.decision is None:
            line = (f"[{o.index + 1:2d}/{self.num_trials}] {o.trial_id:10s} true {true:6s} -> "
                    + ("REJECTED: no known action" if o.rejected else "no decision"))
        else:
            dec = f"{o.decision[0]}({o.decision[1]})"
            pct = "n/a" if not math.isfinite(o.fraction) else f"{100 * o.fraction:5.1f} %"
            line = (f"[{o.index + 1:2d}/{self.num_trials}] {o.trial_id:10s} true {true:6s} -> decided {dec:6s} "
                    f"{'ok   ' if o.correct else 'WRONG'} after {o.latency:.2f} s from onset, at {pct} of the motion")
            if o.rejected:
                line += ", then RETRACTED at its end (no known action)"
        steps = [r.split(" ", 1)[1] for r in o.reaction if r.startswith("step ")]
        others = [r for r in o.reaction if not r.startswith("step")]
        robot = ", ".join(others[:3]) if others else "no reaction event"
        if steps:
            robot += " [" + " > ".join(dict.fromkeys(steps)) + "]"
        self.print(line + f"; robot: {robot}")

    def summary(self) -> dict:
        """Accuracy, mean earliness (correct / all decisions), decided count and reactions completed."""
        with self.lock:
            n = len(self.outcomes)
            dec = [o for o in self.outcomes if o.decision is not None]
            ok = [o for o in dec if o.correct]
            fr_ok = [o.fraction for o in ok if math.isfinite(o.fraction)]
            fr_all = [o.fraction for o in dec if math.isfinite(o.fraction)]
            reacted = sum(any(r.startswith("done") for r in o.reaction) for o in self.outcomes)
            rejected = sum(o.rejected for o in self.outcomes)
        def mean(v: list) -> float:
            return sum(v) / len(v) if v else math.nan

        return {"trials": n, "decided": len(dec), "correct": len(ok), "accuracy": len(ok) / n if n else math.nan,
                "earliness_correct": mean(fr_ok), "earliness_all": mean(fr_all), "reactions_done": reacted,
                "rejected": rejected}


def ensure_model(model: Path, progress: bool = True) -> Path:
    """Train the default behaviour library (generated reaching set, paper training) if ``model`` is missing."""
    from dmp_recognition.evaluation.reproduction import load_or_train

    if not (model / "metadata.json").exists():
        from dmp_recognition.datasets.reaching import generate_reaching

        print(f"no model at {model}: training the behaviour library on the generated reaching set")
        load_or_train(model, generate_reaching(seed=2010).train, progress=progress)
    return model


def run_demo(trials: int = 12, all_trials: bool = False, model: str | None = None, mode: str = "paper",
             upsilon: float = 1.9, speed: float = 1.0, console: bool = False, log: str | None = None,
             hardware: dict | None = None, timeout: float | None = None, extra_args: list | None = None,
             rest: float = 4.0, mode_params: str | None = None) -> int:
    """Run the demo; returns a process exit code (0 when every trial was followed to its end).

    ``mode_params``: YAML mapping of the mode's parameters (roslaunch arg ``mode_params``), e.g.
    ``"{horizon: 3, rest_check: test/data/rest_check_reaching.json}"``.
    """
    import lcm
    import rospy

    from dmp_recognition.datasets.trials import read_trials
    from dmp_recognition.ros.bridge_demo import reaching_test_folder

    ros_home = ROOT / "build" / "ros_home"
    ros_home.mkdir(parents=True, exist_ok=True)
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_HOME=str(ros_home))
    env.pop("ROS_HOSTNAME", None)
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
    os.environ.pop("ROS_HOSTNAME", None)
    lcm_url = f"udpm://239.255.76.67:{20000 + port % 30000}?ttl=0"
    model_path = ensure_model(Path(model) if model else ROOT / "build" / "models" / "reaching_paper")
    folder = reaching_test_folder(2010, ros_home / "dmp_recognition")
    test_set = read_trials(folder)
    limit = len(test_set.trials) if all_trials else int(trials)
    common = [f"model:={model_path}", f"mode:={mode}", f"upsilon:={upsilon}", f"lcm_url:={lcm_url}"]
    if mode_params:
        common.append(f"mode_params:={mode_params}")
    if log:
        launch = ["demo_replay.launch", f"log:={Path(log).resolve()}", f"speed:={speed}"]
    elif hardware:
        launch = ["recognition.launch", f"source:={hardware['source']}", f"framing:={hardware['framing']}",
                  f"robot_backend:={hardware.get('robot_backend', 'mock')}"]
    else:
        # with the console the trials loop until the operator quits; printed mode streams them once
        launch = ["demo.launch", f"limit:={limit}", f"loop:={'true' if console else 'false'}", f"speed:={speed}",
                  f"trials:={folder}", f"rest:={rest}", "wait:=true", "sim_required:=false"]
    cmd = ["roslaunch", "-p", str(port), "--wait", "dmp_recognition", *launch, *common, *(extra_args or [])]
    print(f"ROS master: {env['ROS_MASTER_URI']} (free port), LCM: {lcm_url}")
    print(f"starting: {' '.join(cmd)}")
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)
    launch_log = open(ros_home / "demo_roslaunch.log", "w")  # noqa: SIM115 (closed in finally)
    proc = subprocess.Popen(cmd, env=env, stdout=launch_log, stderr=subprocess.STDOUT, start_new_session=True)
    # the console owns the terminal: the per-trial lines then go to the launch log instead
    printer = (lambda line: print(line, file=launch_log, flush=True)) if console else print
    monitor = DemoMonitor({tr.trial_id: tr for tr in test_set.trials}, speed=speed, printer=printer)
    stop = threading.Event()
    rc = 1
    try:
        deadline = time.monotonic() + 30
        while not _master_up(env["ROS_MASTER_URI"]):
            if time.monotonic() > deadline or core.poll() is not None:
                print("error: the ROS master did not start; see build/ros_home/log")
                return 1
            time.sleep(0.2)
        rospy.init_node("demo_monitor", anonymous=True, disable_signals=True)
        from dmp_recognition.msg import Decision, MarkerFrame, ReactionEvent, RecognitionSignals

        rospy.Subscriber("/recognizer/marker_frames", MarkerFrame, monitor.on_frame, queue_size=100)
        rospy.Subscriber("/recognizer/decision", Decision, monitor.on_decision)
        rospy.Subscriber("/icub_controller/events", ReactionEvent, monitor.on_reaction)
        rospy.Subscriber("/recognizer/signals", RecognitionSignals, monitor.on_signals, queue_size=100)
        lc = lcm.LCM(lcm_url)
        from dmp_recognition_lcm import sim_trial_event_t

        lc.subscribe(SIM_CHANNEL, lambda ch, data: monitor.on_sim_event(sim_trial_event_t.decode(data)))
        threading.Thread(target=_lcm_loop, args=(lc, stop), daemon=True).start()
        if console:
            console_cmd = [str(ROOT / "scripts" / "operator_console")]
            print("opening the operator console (quit it to stop the demo)")
            subprocess.call(console_cmd, env=env)
            rc = 0
            return rc
        budget = timeout or (60.0 + limit * (3.0 + rest) * 1.5 / max(speed, 1e-3))
        print(f"streaming {limit} held-out test trials with {rest:.0f} s rests "
              f"(about {limit * (2.6 + rest) / speed:.0f} s)\n")
        t_end = time.monotonic() + budget
        while not monitor.done.wait(0.5):
            if proc.poll() is not None:
                print(f"error: roslaunch exited with code {proc.returncode}; log: {ros_home / 'demo_roslaunch.log'}")
                return 1
            if time.monotonic() > t_end:
                print(f"error: the demo did not finish within {budget:.0f} s")
                break
        s = monitor.summary()
        if s["trials"]:
            print(f"\nsummary: {s['correct']}/{s['trials']} correct (accuracy {100 * s['accuracy']:.1f} %), "
                  f"{s['decided']} decided; mean decision at {_pct(s['earliness_correct'])} of the motion "
                  f"(correct decisions), {_pct(s['earliness_all'])} (all decisions); robot reactions completed: "
                  f"{s['reactions_done']}" + (f"; rejected (no known action): {s['rejected']}"
                                              if s["rejected"] else ""))
        expected = s["trials"] if (log or hardware) else limit
        rc = 0 if monitor.done.is_set() and s["trials"] == expected and s["trials"] > 0 else 1
        return rc
    finally:
        stop.set()
        for p in (proc, core):
            _stop(p)
        launch_log.close()
        print("demo stopped: roslaunch and roscore shut down")


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} %"


def _master_up(uri: str) -> bool:
    import xmlrpc.client

    try:
        xmlrpc.client.ServerProxy(uri).getSystemState("/demo")
        return True
    except OSError:
        return False


def _lcm_loop(lc, stop: threading.Event) -> None:
    while not stop.is_set():
        lc.handle_timeout(100)


def _stop(p: subprocess.Popen, grace: float = 10.0) -> None:
    if p.poll() is not None:
        return
    try:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(grace)
    except (subprocess.TimeoutExpired, ProcessLookupError):
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
