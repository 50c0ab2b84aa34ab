"""An in-memory stack for the console: tests drive the UI with it, and ``operator_console --fake`` shows the
console without ROS (e.g. to check the terminal rendering or to rehearse the key bindings).

:class:`FakeStackClient` records every command (``calls``), answers with configurable results, can leave
chosen commands unanswered (to show that the console never hangs) and, with ``simulate=True``, runs
:class:`SimulatedStack`: marker frames, recognition signals, decisions, reaction events and joint states of
repeated reaching episodes at the mocap rate. Messages are plain namespaces with the fields of the ROS
messages (the state model is duck-typed), so nothing here needs rospy.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import Future
from types import SimpleNamespace

import numpy as np

from dmp_recognition.console.client import CallResult, StackClient, call_in_thread

SIM_RATE_HZ = 30.0
SIM_OBJECTS = {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)}
SIM_START = (0.10, -0.25, 0.95)
SIM_BEHAVIOURS = ("R", "D", "L")
SIM_REST_S = 1.5
SIM_MOTION_S = 1.2
SIM_JOINTS = (
    "neck_pitch",
    "neck_roll",
    "neck_yaw",
    "eyes_tilt",
    "eyes_version",
    "eyes_vergence",
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
)


def _header(frame_id: str = "world") -> SimpleNamespace:
    return SimpleNamespace(stamp=time.time(), frame_id=frame_id, seq=0)


def signals_message(
    episode: int,
    state: int,
    behaviours=(),
    objects=(),
    signals=(),
    elapsed: float = 0.0,
    frames: int = 0,
    mode: str = "paper",
    errors=None,
) -> SimpleNamespace:
    """Fields of ``dmp_recognition/RecognitionSignals`` (state: 0 IDLE, 1 OBSERVING, 2 DECIDED, 3 REJECTED)."""
    return SimpleNamespace(
        header=_header(),
        episode=episode,
        state=state,
        mode=mode,
        behaviours=list(behaviours),
        objects=list(objects),
        signals=[float(s) for s in signals],
        cumulative_errors=list(errors) if errors is not None else [0.0] * len(signals),
        elapsed=float(elapsed),
        frames=int(frames),
    )


def decision_message(
    episode: int,
    behaviour: str,
    obj: str,
    latency: float,
    ratio: float = 2.0,
    threshold: float = 1.9,
    frames: int = 10,
    mode: str = "paper",
) -> SimpleNamespace:
    """Fields of ``dmp_recognition/Decision``."""
    return SimpleNamespace(
        header=_header(),
        episode=episode,
        behaviour=behaviour,
        object=obj,
        object_position=SimpleNamespace(x=0.0, y=0.0, z=0.0),
        ratio=float(ratio),
        threshold=float(threshold),
        latency=float(latency),
        frames=int(frames),
        mode=mode,
    )


def marker_frame_message(sequence: int, markers: dict, device_time: float = math.nan) -> SimpleNamespace:
    """Fields of ``dmp_recognition/MarkerFrame`` from ``{name: (x, y, z) or None (not visible)}``."""
    names = list(markers)
    pos = [
        SimpleNamespace(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        if p is not None
        else SimpleNamespace(x=math.nan, y=math.nan, z=math.nan)
        for p in markers.values()
    ]
    return SimpleNamespace(
        header=_header(),
        sequence=int(sequence),
        device_time=float(device_time),
        tcm_ids=[1] * len(names),
        led_ids=list(range(1, len(names) + 1)),
        names=names,
        positions=pos,
        visible=[p is not None for p in markers.values()],
    )


def joint_state_message(names, positions, velocities=()) -> SimpleNamespace:
    """Fields of ``sensor_msgs/JointState`` (radians, rad/s)."""
    return SimpleNamespace(
        header=_header(""),
        name=list(names),
        position=[float(p) for p in positions],
        velocity=[float(v) for v in velocities],
        effort=[],
    )


def bool_message(value: bool) -> SimpleNamespace:
    """Fields of ``std_msgs/Bool``."""
    return SimpleNamespace(data=bool(value))


def reaction_event_message(
    kind: int,
    reaction_id: int,
    episode: int,
    behaviour: str,
    obj: str,
    step: str = "",
    step_kind: str = "",
    step_index: int = -1,
    part: str = "",
    detail: str = "",
    reason: str = "",
) -> SimpleNamespace:
    """Fields of ``dmp_recognition/ReactionEvent`` (kind: 0 STARTED, 1 STEP, 2 DONE, 3 REFUSED, ...)."""
    return SimpleNamespace(
        header=_header(""),
        kind=kind,
        reaction_id=reaction_id,
        episode=episode,
        behaviour=behaviour,
        object=obj,
        step=step,
        step_kind=step_kind,
        step_index=step_index,
        part=part,
        joint_names=[],
        targets=[],
        has_target_point=False,
        target_point=SimpleNamespace(x=0.0, y=0.0, z=0.0),
        detail=detail,
        reason=reason,
    )


def diagnostics_message(statuses) -> SimpleNamespace:
    """Fields of ``diagnostic_msgs/DiagnosticArray`` from ``[(name, level, message, {key: value}), ...]``."""
    return SimpleNamespace(
        header=_header(""),
        status=[
            SimpleNamespace(
                name=n,
                level=lv,
                message=m,
                hardware_id="",
                values=[SimpleNamespace(key=k, value=str(v)) for k, v in vals.items()],
            )
            for n, lv, m, vals in statuses
        ],
    )


class FakeStackClient(StackClient):
    """Commands recorded and answered in memory (see the module docstring).

    Parameters
    ----------
    stack_up : bool, optional (default: True)
        Report master and nodes as running at start.
    simulate : bool, optional (default: False)
        Run a :class:`SimulatedStack` feeding the state.
    timeout_s : float, optional (default: 1.0)
        Timeout of every command (only matters for commands listed in ``hang``).
    responses : dict, optional
        Command -> ``(ok, message, data)`` (default: success).
    hang : iterable of str, optional
        Commands that never answer (their futures resolve by timeout).
    idle : bool, optional (default: False)
        With ``simulate``: the actor stands still (rest frames, IDLE signals, joint states; no episode).
    """

    def __init__(
        self,
        stack_up: bool = True,
        simulate: bool = False,
        timeout_s: float = 1.0,
        responses: dict | None = None,
        hang=(),
        idle: bool = False,
    ) -> None:
        self.stack_up = stack_up
        self.simulate = simulate
        self.idle = bool(idle)
        self.timeout_s = float(timeout_s)
        self.responses = dict(responses or {})
        self.hang = set(hang)
        self.calls: list = []
        self.state = None
        self.sim: SimulatedStack | None = None
        self._lock = threading.Lock()
        self._release = threading.Event()
        self.services = {
            "arm": "/icub_controller/arm",
            "estop": "/icub_controller/estop",
            "reset_estop": "/icub_controller/reset",
            "reset_episode": "/recognizer/reset",
            "set_threshold": "/recognizer/set_threshold",
            "load_model": "/recognizer/load_model",
        }

    def describe(self) -> str:
        """``fake stack``."""
        return "fake stack (no ROS)"

    def start(self, state) -> None:
        """Report the (fake) graph into ``state``; start the simulation when asked."""
        self.state = state
        uri = "fake://"
        state.set_master(uri, self.stack_up, "fake master" if self.stack_up else "fake: stack down")
        if self.stack_up:
            state.set_ros_ready(True, "fake stack")
            state.set_node("recognizer", "up", "fake")
            state.set_node("controller", "up", "fake")
        if self.simulate:
            self.sim = SimulatedStack(state, idle=self.idle)
            self.sim.start()

    def master_down(self) -> None:
        """The ROS master goes away (killed or restarting): the master ping fails and no message arrives any more
        (the console's subscriptions are registered with the old master)."""
        if self.sim is not None:
            self.sim.silent.set()
        if self.state is not None:
            self.state.set_master("fake://", False, "fake: connection refused")

    def master_up(self, nodes_running: bool = False) -> None:
        """The master is back. ``nodes_running``: the nodes were restarted with it and publish again (the
        console resubscribed); else they are missing (a bare ``roscore`` restart leaves no node registered)."""
        if self.state is None:
            return
        self.state.set_master("fake://", True, "fake master")
        for role in ("recognizer", "controller"):
            self.state.set_node(
                role,
                "up" if nodes_running else "missing",
                "fake" if nodes_running else "not registered with the new master",
            )
        if nodes_running and self.sim is not None:
            self.sim.silent.clear()

    def stop(self) -> None:
        """Stop the simulation; release hung calls."""
        self._release.set()
        if self.sim is not None:
            self.sim.stop()

    def commands(self) -> list:
        """Names of the commands called so far, in order."""
        with self._lock:
            return [c for c, _ in self.calls]

    def _call(self, command: str, *args) -> Future:
        with self._lock:
            self.calls.append((command, args))
        service = self.services[command]
        if not self.stack_up:
            fut: Future = Future()
            fut.set_result(CallResult(False, f"service {service} is not available: the stack is not running", service))
            return fut

        def fn():
            if command in self.hang:
                self._release.wait()
                return False, "released", {}
            if self.sim is not None:
                return self.sim.handle(command, *args)
            ok, message, data = self.responses.get(command, (True, f"{command} done", {}))
            if command == "load_model" and ok and "behaviours" not in data:
                data = {**data, "behaviours": list(SIM_BEHAVIOURS), "applied": True}
            if command == "set_threshold" and ok and "applied" not in data:
                data = {**data, "applied": True}
            return ok, message, data

        return call_in_thread(fn, service, self.timeout_s)

    def arm(self, on: bool) -> Future:
        """Record ``arm``."""
        return self._call("arm", bool(on))

    def estop(self) -> Future:
        """Record ``estop``."""
        return self._call("estop")

    def reset_estop(self) -> Future:
        """Record ``reset_estop``."""
        return self._call("reset_estop")

    def reset_episode(self) -> Future:
        """Record ``reset_episode``."""
        return self._call("reset_episode")

    def set_threshold(self, value: float) -> Future:
        """Record ``set_threshold``."""
        return self._call("set_threshold", float(value))

    def load_model(self, path: str) -> Future:
        """Record ``load_model``."""
        return self._call("load_model", str(path))


class SimulatedStack:
    """Repeated reaching episodes at :data:`SIM_RATE_HZ`: marker frames, signals (eq. 7-like softmax of a
    distance to each hypothesis), a decision by the ratio rule, reaction events, joint states, diagnostics.

    Not a model of the recognizer: just plausible traffic for the panels. ``idle``: the wrist rests at the start
    point (marker noise only), the recognizer stays IDLE, the robot's joints hold still.
    """

    def __init__(self, state, seed: int = 0, rate_hz: float = SIM_RATE_HZ, idle: bool = False) -> None:
        self.state = state
        self.idle = bool(idle)
        self.rate_hz = float(rate_hz)
        self.rng = np.random.default_rng(seed)
        self.threshold = 1.9
        self.model = "test/data/model_reaching"
        self.armed, self.estopped = True, False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="simulated stack", daemon=True)
        self._reset = threading.Event()
        self.silent = threading.Event()  # set: nothing reaches the console (master gone, nodes dead)
        self.episode = 0
        self.reaction = 0

    def start(self) -> None:
        """Start the traffic thread."""
        self.state.on_armed(bool_message(self.armed))
        self.state.on_estopped(bool_message(self.estopped))
        self._thread.start()

    def stop(self) -> None:
        """Stop the traffic thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def handle(self, command: str, *args) -> tuple:
        """Answer a command like the real nodes would."""
        if command == "arm":
            if args[0] and self.estopped:
                return False, "cannot arm: e-stop latched (console); reset first", {}
            self.armed = bool(args[0])
            self.state.on_armed(bool_message(self.armed))
            return True, "armed" if self.armed else "disarmed", {}
        if command == "estop":
            self.estopped, self.armed = True, False
            self.state.on_estopped(bool_message(True))
            self.state.on_armed(bool_message(False))
            return True, "e-stop latched", {}
        if command == "reset_estop":
            was, self.estopped = self.estopped, False
            self.state.on_estopped(bool_message(False))
            return True, "e-stop reset; arm to move" if was else "e-stop was not latched", {}
        if command == "reset_episode":
            self._reset.set()
            return True, f"episode {self.episode} ended by reset", {}
        if command == "set_threshold":
            if not args[0] >= 1.0:
                return False, f"threshold (Upsilon) must be >= 1, got {args[0]}", {"applied": False}
            self.threshold = float(args[0])
            return True, f"Upsilon {args[0]:g} applies now", {"applied": True}
        if command == "load_model":
            self.model = str(args[0])
            return True, f"model {args[0]} applies now", {"applied": True, "behaviours": list(SIM_BEHAVIOURS)}
        return False, f"unknown command {command}", {}

    def _markers(self, hand) -> dict:
        return {"wrist": None if hand is None else tuple(hand), **SIM_OBJECTS}

    def _run(self) -> None:
        dt = 1.0 / self.rate_hz
        seq = 0
        labels = [(b, o) for b in SIM_BEHAVIOURS for o in SIM_OBJECTS]
        start = np.asarray(SIM_START)
        next_tick = time.monotonic()
        t_diag = 0.0
        while not self._stop.is_set():
            self.episode += 0 if self.idle else 1
            target_k = int(self.rng.integers(len(labels)))
            b, o = labels[target_k]
            offset = {"R": (-0.01, -0.07, 0.0), "D": (-0.07, 0.0, 0.0), "L": (-0.01, 0.07, 0.0)}[b]
            goal = start if self.idle else np.asarray(SIM_OBJECTS[o]) + np.asarray(offset)
            n_rest, n_move = int(SIM_REST_S * self.rate_hz), int(SIM_MOTION_S * self.rate_hz)
            decided = False
            self._reset.clear()
            for k in range(n_rest + n_move + n_rest):
                if self._stop.is_set():
                    return
                if self.silent.is_set():  # the console's subscriptions deliver nothing
                    next_tick += dt
                    self._stop.wait(max(0.0, next_tick - time.monotonic()))
                    continue
                moving = n_rest <= k < n_rest + n_move
                s = min(max((k - n_rest) / n_move, 0.0), 1.0)
                u = s**3 * (10 - 15 * s + 6 * s**2)
                hand = start + (goal - start) * u + self.rng.normal(0, 0.0003, 3)
                seq += 1
                self.state.on_marker_frame(marker_frame_message(seq, self._markers(hand), seq * dt))
                in_episode = (
                    not self.idle
                    and n_rest <= k < n_rest + n_move + int(0.3 * self.rate_hz)
                    and not self._reset.is_set()
                )
                if in_episode:
                    elapsed = (k - n_rest) * dt
                    dist = np.array([1.0 if j == target_k else 2.0 + j % 3 for j in range(len(labels))])
                    logits = -dist * 2.0 * s + self.rng.normal(0, 0.05, len(labels))
                    sig = np.exp(logits - logits.max())
                    sig /= sig.sum()
                    top = np.sort(sig)[::-1]
                    state = 2 if decided else 1
                    if not decided and top[0] / top[1] >= self.threshold:
                        decided, state = True, 2
                        self.state.on_decision(
                            decision_message(
                                self.episode, b, o, elapsed, float(top[0] / top[1]), self.threshold, k - n_rest + 1
                            )
                        )
                        self._react(b, o)
                    self.state.on_signals(
                        signals_message(
                            self.episode,
                            state,
                            [lb for lb, _ in labels],
                            [lo for _, lo in labels],
                            sig,
                            elapsed,
                            k - n_rest + 1,
                        )
                    )
                else:
                    self.state.on_signals(signals_message(self.episode, 0))
                if (self.idle or not moving) and k % 3 == 0:
                    self.state.on_joint_states(
                        joint_state_message(
                            SIM_JOINTS,
                            [
                                0.1 * math.sin((0.0 if self.idle else 0.3 * seq * dt) + j)
                                for j in range(len(SIM_JOINTS))
                            ],
                            [0.0] * len(SIM_JOINTS),
                        )
                    )
                if seq * dt - t_diag >= 1.0:
                    t_diag = seq * dt
                    self.state.on_diagnostics(
                        diagnostics_message(
                            [
                                (
                                    "recognizer: input",
                                    0,
                                    f"receiving at {self.rate_hz:.1f} Hz",
                                    {"Input rate (Hz)": "30.0"},
                                ),
                                (
                                    "recognizer: driver",
                                    0,
                                    "driver connected (simulated)",
                                    {"Connection": "connected", "Device input rate (Hz)": "30.0", "Frames dropped": 0},
                                ),
                                (
                                    "recognizer: episodes",
                                    0,
                                    f"episode {self.episode}",
                                    {
                                        "Threshold (Upsilon)": self.threshold,
                                        "Model": self.model,
                                        "Behaviours": ", ".join(SIM_BEHAVIOURS),
                                        "Mode": "paper",
                                        "Change pending (applies at episode end)": False,
                                    },
                                ),
                                (
                                    "icub_controller: safety",
                                    2 if self.estopped else (0 if self.armed else 1),
                                    "E-STOP" if self.estopped else ("armed" if self.armed else "disarmed"),
                                    {
                                        "backend": "mock (simulated)",
                                        "armed": self.armed,
                                        "estop": self.estopped,
                                        "estop_reason": "console" if self.estopped else "",
                                        "arm_message": "",
                                    },
                                ),
                            ]
                        )
                    )
                next_tick += dt
                self._stop.wait(max(0.0, next_tick - time.monotonic()))

    def _react(self, b: str, o: str) -> None:
        if not self.armed:
            self.state.on_reaction_event(reaction_event_message(3, 0, self.episode, b, o, reason="disarmed"))
            return
        self.reaction += 1
        self.state.on_reaction_event(reaction_event_message(0, self.reaction, self.episode, b, o))
        self.state.on_reaction_event(
            reaction_event_message(1, self.reaction, self.episode, b, o, "look", "gaze", 0, "head", f"look at {o}")
        )
