"""The demo (``make demo``): start a ROS master on a free port and a launch file, follow every motion, print the
true and the decided action, the decision time and % of the motion, and the robot's reaction, then the summary,
and shut the whole stack down.

Three inputs:

- simulated hardware (default, ``demo.launch``: device simulator -> VZ4000 driver -> LCM -> recognizer -> mock
  iCub). Ground truth comes from the simulator's LCM side channel (``sim_trial_event_t``: which trial starts and
  ends, with its label). The % of the motion uses the offline trimmed motion of the streamed trial (0.05 m/s, as
  in the evaluation): (decision time in the trial - trimmed onset) / trimmed duration.
- a recorded LCM log (``demo_replay.launch``): the same, from the simulator events recorded in the log.
- real hardware (``recognition.launch`` on a VZ4000 relay): no ground truth. Every recognizer episode is one line;
  the % of the motion is on the episode scale the operator console uses: latency / (episode length - the
  recognizer's ``segmentation/rest_duration``). It runs until the user stops it.

Decisions come from ``/recognizer/decision``, episode states from ``/recognizer/signals``, the robot's reaction
from ``/icub_controller/events``. SIGINT, SIGTERM and SIGHUP stop the demo: roscore, roslaunch and every process
they started (each node runs in a session of its own) are stopped, so no node is left and the master's port is
free.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from dmp_recognition import paths
from dmp_recognition.local_ports import free_port
from dmp_recognition.recognition import episodes as ep

SIM_CHANNEL = "VZ4000_SIM_TRIALS"
REPORT_DELAY_S = 3.0  # after the last trial, wait this long for its reaction events
REACTION_WAIT_S = 15.0  # a trial's line waits at most this long for the end of its reaction
REACTION_ENDS = ("done", "refused", "preempted", "aborted")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
DEFAULT_MODEL = "test/data/model_reaching"  # the shipped library (generated reaching set, paper training)
SIGNALS_IDLE, SIGNALS_REJECTED = 0, 3  # dmp_recognition/RecognitionSignals states


def work_dir() -> Path:
    """The demo's ROS_HOME: ``build/ros_home`` of the package when writable, else ``$ROS_HOME/dmp_recognition_demo``."""
    candidate = paths.package_root() / "build" / "ros_home"
    try:
        candidate.mkdir(parents=True, exist_ok=True)
        if os.access(candidate, os.W_OK):
            return candidate
    except OSError:
        pass
    fallback = Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "dmp_recognition_demo"
    fallback.mkdir(parents=True, exist_ok=True)
    return fallback


class StopRequested(Exception):
    """Raised in the main thread by SIGINT, SIGTERM or SIGHUP while the demo runs."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(signal.Signals(signum).name)


@contextlib.contextmanager
def stop_on_signals(signals: tuple = STOP_SIGNALS) -> Iterator[list]:
    """Turn the first of ``signals`` into :class:`StopRequested`; later ones are ignored so the clean-up finishes.

    Yields the list of signal numbers received; the previous handlers are restored on exit.
    """
    received: list = []

    def handler(signum: int, _frame) -> None:
        received.append(signum)
        if len(received) == 1:
            raise StopRequested(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield received
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _proc_table() -> dict:
    """pid -> (parent pid, start time in clock ticks since boot, state letter) of every process (Linux /proc)."""
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                raw = f.read()
        except OSError:
            continue
        fields = raw[raw.rfind(")") + 2 :].split()  # after "pid (comm) ": state, ppid, ..., starttime at [19]
        table[int(name)] = (int(fields[1]), int(fields[19]), fields[0])
    return table


def process_tree(pid: int) -> dict:
    """Every running descendant of ``pid`` (not ``pid`` itself): pid -> start time (identifies it against reuse)."""
    table = _proc_table()
    children: dict = {}
    for p, (parent, _, _) in table.items():
        children.setdefault(parent, []).append(p)
    out, todo = {}, [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if table[child][2] != "Z":
                out[child] = table[child][1]
            todo.append(child)
    return out


def alive(procs: dict) -> dict:
    """The processes of ``procs`` (pid -> start time) still running: same pid and start time, not a zombie."""
    table = _proc_table()
    return {p: st for p, st in procs.items() if p in table and table[p][1] == st and table[p][2] != "Z"}


def stop_stack(procs: list, grace: float = 10.0) -> dict:
    """Stop ``procs`` (Popen objects, each leading a process group) and every process they started.

    Each gets SIGINT (roslaunch then stops its nodes), SIGKILL after ``grace`` seconds; descendants still
    running afterwards (nodes roslaunch started in sessions of their own and did not stop) get SIGTERM, then
    SIGKILL after 3 s. Returns the processes that could not be stopped (empty normally).
    """
    tree: dict = {}
    for p in procs:
        if p.poll() is None:
            tree.update(process_tree(p.pid))
    for p in procs:
        _stop(p, grace)
    left = alive(tree)
    for sig, wait_s in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
        for pid in left:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while left and time.monotonic() < deadline:
            time.sleep(0.1)
            left = alive(left)
        if not left:
            break
    return left


def _say(*args, **kwargs) -> None:
    """print() that survives a closed terminal (SIGHUP) or a closed pipe."""
    try:
        print(*args, **kwargs, flush=True)
    except (OSError, ValueError):
        pass


@dataclass
class TrialOutcome:
    """What happened during one streamed trial (or, on live input, one recognizer episode)."""

    index: int
    trial_id: str
    true: tuple | None  # (behaviour, object); None on live input (no ground truth)
    start_host: float
    start_device: float = math.nan
    decision: tuple | None = None
    latency: float = math.nan  # s from the recognizer's onset to its decision
    decision_host: float = math.nan
    fraction: float = math.nan  # of the motion observed at the decision, 0..1
    reaction: list = field(default_factory=list)
    ended: bool = False
    episode: int = -1
    reported: bool = False
    rejected: bool = False  # the recognizer said "no known action" (during the motion or at its end)
    elapsed: float = math.nan  # live input: s from onset to the episode's last signals
    waiting: bool = False  # its line waits for the end of its reaction

    @property
    def correct(self) -> bool:
        """True when the first decision equals the label."""
        return self.true is not None and self.decision is not None and tuple(self.decision) == tuple(self.true)


class DemoMonitor:
    """Collects simulator events (or, ``live``, episode states), decisions and reaction events into
    :class:`TrialOutcome` s and prints one line per trial (thread-safe).

    ``rest_duration`` and ``max_episode_duration`` (s) are the recognizer's segmentation parameters, used on live
    input for the % of the motion: latency / (episode length - rest_duration); unknown for an episode ended by
    the maximum duration.
    """

    def __init__(
        self,
        trials_by_id: dict,
        speed: float = 1.0,
        printer=print,
        live: bool = False,
        rest_duration: float = ep.REST_DURATION_S,
        max_episode_duration: float = ep.MAX_EPISODE_DURATION_S,
    ) -> None:
        self.trials_by_id = trials_by_id
        self.speed = float(speed)
        self.print = printer
        self.live = bool(live)
        self.rest_duration = float(rest_duration)
        self.max_episode_duration = float(max_episode_duration)
        self.lock = threading.Lock()
        self.outcomes: list[TrialOutcome] = []
        self.done = threading.Event()
        self.num_trials = 0
        self._device_time: dict = {}  # bridged frame stamp (host receive time, us) -> device time (s)
        self._stamps: list = []
        self._active: TrialOutcome | None = None  # live: the episode in progress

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
                self.outcomes.append(
                    TrialOutcome(
                        ev.trial_index, ev.trial_id, (ev.behaviour, ev.object), ev.utime * 1e-6, ev.device_time
                    )
                )
            elif ev.event == "end" and previous is not None:
                previous.ended = True
        if ev.event == "start" and previous is not None:
            self._report_when_settled(previous)
        elif ev.event == "done":
            last = self.outcomes[-1] if self.outcomes else None

            def finish() -> None:
                deadline = time.monotonic() + REACTION_WAIT_S
                while last is not None and not self._settled(last) and time.monotonic() < deadline:
                    time.sleep(0.1)
                if last is not None:
                    self._report(last)
                self.done.set()

            threading.Timer(REPORT_DELAY_S, finish).start()

    def _settled(self, o: TrialOutcome) -> bool:
        """True when ``o`` has no decision or its reaction has ended (done, refused, preempted, aborted)."""
        with self.lock:
            return o.decision is None or any(r.split(" ", 1)[0] in REACTION_ENDS for r in o.reaction)

    def _report_when_settled(self, o: TrialOutcome) -> None:
        """Print ``o`` now if its reaction has ended, else when it ends (:meth:`on_reaction`), at the latest when
        a later trial is printed or after ``REACTION_WAIT_S``."""
        if self._settled(o):
            self._report(o)
            return
        with self.lock:
            o.waiting = True
        threading.Timer(REACTION_WAIT_S, self._report, args=(o,)).start()

    def on_frame(self, msg) -> None:
        """``/recognizer/marker_frames``: remember each frame's device time by its stamp."""
        key = int(round(msg.header.stamp.to_sec() * 1e6))
        with self.lock:
            self._device_time[key] = msg.device_time
            self._stamps.append(key)
            if len(self._stamps) > 2000:
                self._device_time.pop(self._stamps.pop(0), None)

    def _episode_outcome(self, episode: int) -> TrialOutcome:
        """Live input: the outcome of recognizer episode ``episode``, created on first sight (call under lock)."""
        o = next((o for o in reversed(self.outcomes) if o.episode == episode), None)
        if o is None:
            o = TrialOutcome(len(self.outcomes), f"episode {episode}", None, time.time(), episode=episode)
            self.outcomes.append(o)
        return o

    def on_decision(self, msg) -> None:
        """``/recognizer/decision``: the first decision during a trial (live: of an episode) is that trial's."""
        with self.lock:
            if self.live:
                cur = self._episode_outcome(int(msg.episode))
            elif self.outcomes:
                cur = self.outcomes[-1]
            else:
                return
            if cur.decision is not None:
                return
            cur.decision = (msg.behaviour, msg.object)
            cur.episode = int(msg.episode)
            cur.latency = float(msg.latency)
            cur.decision_host = msg.header.stamp.to_sec()

    def on_signals(self, msg) -> None:
        """``/recognizer/signals``: a REJECTED state marks the trial of that episode (or the current one); on live
        input the episode states also open and close the outcomes."""
        if self.live:
            self._on_live_signals(msg)
            return
        if msg.state != SIGNALS_REJECTED:
            return
        with self.lock:
            owner = next((o for o in reversed(self.outcomes) if o.episode == msg.episode), None)
            if owner is None and self.outcomes:
                owner = self.outcomes[-1]
            if owner is not None:
                owner.rejected = True

    def _on_live_signals(self, msg) -> None:
        ended, started = [], False
        with self.lock:
            active = self._active
            if msg.state != SIGNALS_IDLE:
                if active is not None and active.episode != int(msg.episode):
                    ended.append(active)
                    active = None
                if active is None:
                    active = self._episode_outcome(int(msg.episode))
                    started = not active.ended
                    if not started:  # a late frame of an episode already closed
                        active = None
                if active is not None:
                    active.elapsed = float(msg.elapsed)
                    active.rejected = active.rejected or msg.state == SIGNALS_REJECTED
            elif active is not None:
                ended.append(active)
                active = None
            self._active = active
            for o in ended:
                o.ended = True
            waiting = [o for o in self.outcomes if o.ended and not o.reported] if started else []
        for o in waiting:  # a new motion started: print the previous ones
            self._report_when_settled(o)
        for o in ended:  # printed once its reaction has ended
            self._report_when_settled(o)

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
            report = owner is not None and owner.waiting and msg.kind in (2, 3, 4, 5)
        if report and owner is not None:
            self._report(owner)

    def _fill_fraction(self, o: TrialOutcome) -> None:
        """% of the motion at the decision.

        Simulated input: on the trimmed scale of the streamed trial, from the deciding frame's device time (immune
        to start-up delays of the stream); from host times scaled by the playback speed only when that frame was
        not seen. Live input: latency / (episode length - rest_duration), as in the operator console.
        """
        if o.decision is None:
            return
        if self.live:
            length = o.elapsed - self.rest_duration
            if o.ended and length > 0 and o.elapsed < self.max_episode_duration - 0.1:
                o.fraction = min(1.0, o.latency / length)
            return
        motion = self._motion(o.trial_id)
        if motion is None or motion[1] <= 0:
            return
        with self.lock:
            dev = self._device_time.get(int(round(o.decision_host * 1e6)), math.nan)
        if math.isfinite(dev) and math.isfinite(o.start_device):
            t_in_trial = dev - o.start_device
        else:
            t_in_trial = (o.decision_host - o.start_host) * self.speed
        o.fraction = max(0.0, (t_in_trial - motion[0]) / motion[1])

    def _report(self, o: TrialOutcome) -> None:
        """Print ``o``'s line (once), after the lines of every earlier outcome not printed yet."""
        with self.lock:
            if o.reported:
                return
            earlier = (
                [e for e in self.outcomes[: self.outcomes.index(o)] if not e.reported] if o in self.outcomes else []
            )
        for e in earlier:
            self._report(e)
        settled = self._settled(o)
        with self.lock:
            if o.reported:
                return
            o.reported = True
        self._fill_fraction(o)
        if o.true is None:
            head = f"[{o.index + 1:2d}] {o.trial_id:10s} ->"
        else:
            true = f"{o.true[0]}({o.true[1]})"
            head = f"[{o.index + 1:2d}/{self.num_trials}] {o.trial_id:10s} true {true:6s} ->"
        if o.decision is None:
            line = f"{head} " + ("REJECTED: no known action" if o.rejected else "no decision")
        else:
            dec = f"{o.decision[0]}({o.decision[1]})"
            pct = "n/a" if not math.isfinite(o.fraction) else f"{100 * o.fraction:5.1f} %"
            verdict = "" if o.true is None else ("ok    " if o.correct else "WRONG ")
            line = f"{head} decided {dec:6s} {verdict}after {o.latency:.2f} s from onset, at {pct} of the motion"
            if o.rejected:
                line += ", then RETRACTED at its end (no known action)"
        steps = [r.split(" ", 1)[1] for r in o.reaction if r.startswith("step ")]
        others = [r for r in o.reaction if not r.startswith("step")]
        robot = ", ".join(others[:3]) if others else "no reaction event"
        if steps:
            robot += " [" + " > ".join(dict.fromkeys(steps)) + "]"
        if not settled and others:
            robot += " (still running)"
        self.print(line + f"; robot: {robot}")

    def flush(self) -> None:
        """Print every outcome not printed yet (the demo is stopping)."""
        with self.lock:
            waiting = [o for o in self.outcomes if not o.reported]  # an episode still running: % unknown
        for o in waiting:
            self._report(o)

    def summary(self) -> dict:
        """Accuracy (NaN on live input), mean earliness (correct / all decisions), decided count, reactions
        completed, rejected count."""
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

        return {
            "trials": n,
            "decided": len(dec),
            "correct": len(ok),
            "accuracy": len(ok) / n if n and not self.live else math.nan,
            "earliness_correct": mean(fr_ok),
            "earliness_all": mean(fr_all),
            "reactions_done": reacted,
            "rejected": rejected,
        }

    def summary_line(self) -> str:
        """The summary as printed at the end of the demo."""
        s = self.summary()
        tail = f"robot reactions completed: {s['reactions_done']}"
        if self.live:
            return (
                f"summary: {s['trials']} episodes, {s['decided']} decided, {s['rejected']} rejected (no known "
                f"action); no ground truth on live input; mean decision at {_pct(s['earliness_all'])} of the "
                f"motion (episode scale); {tail}"
            )
        return (
            f"summary: {s['correct']}/{s['trials']} correct (accuracy {100 * s['accuracy']:.1f} %), "
            f"{s['decided']} decided; mean decision at {_pct(s['earliness_correct'])} of the motion (correct "
            f"decisions), {_pct(s['earliness_all'])} (all decisions); {tail}"
            + (f"; rejected (no known action): {s['rejected']}" if s["rejected"] else "")
        )


def run_demo(
    trials: int = 12,
    all_trials: bool = False,
    model: str | None = None,
    mode: str = "paper",
    upsilon: float = 1.9,
    speed: float = 1.0,
    console: bool = False,
    log: str | None = None,
    hardware: dict | None = None,
    timeout: float | None = None,
    extra_args: list | None = None,
    rest: float = 4.0,
    mode_params: str | None = None,
) -> int:
    """Run the demo; returns a process exit code.

    0 when every simulated trial was followed to its end (live input: when the user stopped it or ``timeout``
    seconds, s, passed); 128 + the signal number when a signal stopped a simulated run; 1 on failure.
    ``model``: behaviour library folder (it must exist; default: the shipped ``test/data/model_reaching``).
    ``mode_params``: YAML mapping of the mode's parameters (roslaunch arg ``mode_params``), e.g.
    ``"{horizon: 3, rest_check: test/data/rest_check_reaching.json}"``. ``hardware``: ``source``, ``framing``,
    ``robot_backend`` of a real VZ4000 relay (``recognition.launch``).
    """
    procs: list = []
    with stop_on_signals():
        try:
            return _run(
                procs,
                trials,
                all_trials,
                model,
                mode,
                upsilon,
                speed,
                console,
                log,
                hardware,
                timeout,
                extra_args or [],
                rest,
                mode_params,
            )
        except StopRequested as exc:  # raised before the monitor ran (start-up)
            _say(f"demo stopped by {exc} during start-up")
            return 128 + exc.signum
        finally:
            if procs:
                left = stop_stack(procs)
                _say(
                    "demo stopped: roslaunch and roscore shut down"
                    if not left
                    else f"demo stopped; processes that did not stop: {sorted(left)}"
                )


def _run(
    procs: list,
    trials: int,
    all_trials: bool,
    model: str | None,
    mode: str,
    upsilon: float,
    speed: float,
    console: bool,
    log: str | None,
    hardware: dict | None,
    timeout: float | None,
    extra_args: list,
    rest: float,
    mode_params: str | None,
) -> int:
    import lcm
    import rospy

    from dmp_recognition.datasets.trials import read_trials
    from dmp_recognition.ros.bridge_demo import reaching_test_folder

    ros_home = work_dir()
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_HOME=str(ros_home))
    env.pop("ROS_HOSTNAME", None)
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
    os.environ.pop("ROS_HOSTNAME", None)
    lcm_url = f"udpm://239.255.76.67:{20000 + port % 30000}?ttl=0"
    model_path = paths.share_path(model or DEFAULT_MODEL)
    live = bool(hardware) and not log
    trials_by_id: dict = {}
    limit = 0
    if not live:
        folder = reaching_test_folder(2010, ros_home / "dmp_recognition")
        test_set = read_trials(folder)
        trials_by_id = {tr.trial_id: tr for tr in test_set.trials}
        limit = len(test_set.trials) if all_trials else int(trials)
    common = [f"model:={model_path}", f"mode:={mode}", f"upsilon:={upsilon}", f"lcm_url:={lcm_url}"]
    if mode_params:
        common.append(f"mode_params:={mode_params}")
    if log:
        launch = ["demo_replay.launch", f"log:={Path(log).resolve()}", f"speed:={speed}"]
    elif live and hardware is not None:
        launch = [
            "recognition.launch",
            f"source:={hardware['source']}",
            f"framing:={hardware['framing']}",
            f"robot_backend:={hardware.get('robot_backend', 'mock')}",
        ]
    else:
        # with the console the trials loop until the operator quits; printed mode streams them once
        launch = [
            "demo.launch",
            f"limit:={limit}",
            f"loop:={'true' if console else 'false'}",
            f"speed:={speed}",
            f"trials:={folder}",
            f"rest:={rest}",
            "wait:=true",
            "sim_required:=false",
        ]
    cmd = ["roslaunch", "-p", str(port), "--wait", "dmp_recognition", *launch, *common, *extra_args]
    _say(f"ROS master: {env['ROS_MASTER_URI']} (free port), LCM: {lcm_url}")
    _say(f"starting: {' '.join(cmd)}")
    launch_log_path = ros_home / "demo_roslaunch.log"
    with open(launch_log_path, "w") as launch_log:
        procs.append(
            subprocess.Popen(
                ["roscore", "-p", str(port)],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        core = procs[-1]
        procs.append(
            subprocess.Popen(cmd, env=env, stdout=launch_log, stderr=subprocess.STDOUT, start_new_session=True)
        )
        proc = procs[-1]
        # the console owns the terminal: the per-trial lines then go to the launch log instead
        printer = (lambda line: print(line, file=launch_log, flush=True)) if console else _say
        stop = threading.Event()
        try:
            deadline = time.monotonic() + 30
            while not _master_up(env["ROS_MASTER_URI"]):
                if time.monotonic() > deadline or core.poll() is not None:
                    _say(f"error: the ROS master did not start; see {ros_home / 'log'}")
                    return 1
                time.sleep(0.2)
            rospy.init_node("demo_monitor", anonymous=True, disable_signals=True)
            from dmp_recognition.msg import Decision, MarkerFrame, ReactionEvent, RecognitionSignals

            monitor = DemoMonitor(trials_by_id, speed=speed, printer=printer, live=live)
            rospy.Subscriber("/recognizer/marker_frames", MarkerFrame, monitor.on_frame, queue_size=100)
            rospy.Subscriber("/recognizer/decision", Decision, monitor.on_decision)
            rospy.Subscriber("/icub_controller/events", ReactionEvent, monitor.on_reaction)
            rospy.Subscriber("/recognizer/signals", RecognitionSignals, monitor.on_signals, queue_size=100)
            lc = lcm.LCM(lcm_url)
            from dmp_recognition_lcm import sim_trial_event_t

            lc.subscribe(SIM_CHANNEL, lambda ch, data: monitor.on_sim_event(sim_trial_event_t.decode(data)))
            threading.Thread(target=_lcm_loop, args=(lc, stop), daemon=True).start()
            if console:
                _say("opening the operator console (quit it to stop the demo)")
                procs.append(subprocess.Popen([str(paths.share_path("scripts/operator_console"))], env=env))
                procs[-1].wait()
                return 0
            return _follow(monitor, proc, live, limit, rest, speed, timeout, hardware, log, launch_log_path)
        finally:
            stop.set()


def _follow(
    monitor: DemoMonitor,
    proc: subprocess.Popen,
    live: bool,
    limit: int,
    rest: float,
    speed: float,
    timeout: float | None,
    hardware: dict | None,
    log: str | None,
    launch_log: Path,
) -> int:
    """Print the trials as they end, then the summary; returns the exit code (see :func:`run_demo`)."""
    import rospy

    stopped: StopRequested | None = None
    finished = False
    if live:
        monitor.rest_duration = float(rospy.get_param("/recognizer/segmentation/rest_duration", 0.3))
        monitor.max_episode_duration = float(rospy.get_param("/recognizer/segmentation/max_episode_duration", 5.0))
        budget = timeout if timeout else math.inf
        _say(f"following the recognizer's episodes on {(hardware or {}).get('source')}; stop with Ctrl-C\n")
    elif log:
        budget = timeout or (60.0 + limit * (3.0 + rest) * 1.5 / max(speed, 1e-3))
        _say(f"replaying {log} at speed {speed:g}: its recorded trials, with the rests they were recorded with\n")
    else:
        budget = timeout or (60.0 + limit * (3.0 + rest) * 1.5 / max(speed, 1e-3))
        _say(
            f"streaming {limit} held-out test trials with {rest:g} s rests "
            f"(about {limit * (2.6 + rest) / speed:.0f} s)\n"
        )
    t_end = time.monotonic() + budget
    try:
        while not monitor.done.wait(0.5):
            if proc.poll() is not None:
                _say(f"error: roslaunch exited with code {proc.returncode}; log: {launch_log}")
                return 1
            if time.monotonic() > t_end:
                if not live:
                    _say(f"error: the demo did not finish within {budget:.0f} s")
                break
        finished = monitor.done.is_set()
    except StopRequested as exc:
        stopped = exc
        _say(f"\nstopping ({exc})")
    monitor.flush()
    s = monitor.summary()
    if s["trials"] or live:
        _say("\n" + monitor.summary_line())
    if live:
        return 0
    if stopped is not None:
        return 128 + stopped.signum
    expected = s["trials"] if (log or hardware) else limit
    return 0 if finished and s["trials"] == expected and s["trials"] > 0 else 1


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
    """SIGINT to ``p``'s process group (``p`` itself when it shares ours), SIGKILL after ``grace`` seconds."""
    if p.poll() is not None:
        return
    try:
        own_group = os.getpgid(p.pid) != os.getpgrp()
    except ProcessLookupError:
        return

    def send(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            if own_group:
                os.killpg(p.pid, sig)
            else:
                p.send_signal(sig)

    try:
        send(signal.SIGINT)
        p.wait(grace)
    except subprocess.TimeoutExpired:
        send(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(5.0)
