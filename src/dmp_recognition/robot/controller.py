"""The robot controller: the single gate between decisions / manual commands and a backend.

Everything that moves goes through :class:`RobotController`: it refuses motion unless armed and not e-stopped,
checks targets and speeds against :class:`~dmp_recognition.robot.safety.SafetyLimits`, enforces one owner per
actuator, runs the reaction executor and manual trajectories on its clock, publishes joint and face state at a
fixed rate, and trips the watchdog when the backend stops answering. No rospy here: the ROS node is a thin adapter
that calls :meth:`on_decision`, :meth:`command_trajectory`, :meth:`arm`, :meth:`estop`, ... and :meth:`tick`.

Reaction preemption policy (``reactions.preemption``):

- ``preempt`` (default): a decision for a *different* class while a reaction runs cancels it safely - the parts it
  moved are stopped (``set stos``), eyelids closed by its blink are reopened, its actuators are released, a
  ``preempted`` event is published - and the new reaction starts from the current posture (constant-time moves
  compute their speeds from the encoders, so nothing jumps). A decision for the *same* class is refused as a
  duplicate and the running reaction continues.
- ``ignore``: every decision during a reaction is refused (event ``refused``, reason ``busy``).

Decisions are refused while disarmed or e-stopped, and when a part they need is owned by a manual trajectory.

Retraction (:meth:`RobotController.on_retraction`): when the recognizer rejects an episode it already decided
("no known action", e.g. its rest check at the end of the motion), a reaction of that episode that is still running
is cancelled the same safe way (event ``aborted``, reason ``retracted: ...``); a finished one is left as it is.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from dmp_recognition.robot.backend import RobotBackend
from dmp_recognition.robot.blinker import Blinker
from dmp_recognition.robot.clock import Clock, WallClock
from dmp_recognition.robot.errors import (
    BackendUnavailable,
    CommandRefused,
    EStopLatched,
    LimitViolation,
    NotArmed,
    RobotError,
)
from dmp_recognition.robot.executor import ReactionExecutor
from dmp_recognition.robot.model import (
    EVENT_ABORTED,
    EVENT_DONE,
    EVENT_PREEMPTED,
    EVENT_REFUSED,
    EVENT_STARTED,
    EVENT_STEP,
    DecisionInput,
    FaceState,
    JointStateSample,
    ReactionEvent,
)
from dmp_recognition.robot.reactions import ReactionLibrary
from dmp_recognition.robot.safety import ActuatorOwnership, EStop, SafetyLimits, Watchdog

log = logging.getLogger("dmp_recognition.robot.controller")
MANUAL = "manual"
_RAW_ACTUATOR = {"S": "eyelids", "L": "eyebrows", "R": "eyebrows", "M": "mouth"}
_FACE_ACTUATORS = {
    "leb": ("eyebrows",),
    "reb": ("eyebrows",),
    "mou": ("mouth",),
    "eli": ("eyelids",),
    "all": ("eyebrows", "mouth", "eyelids"),
}


@dataclass
class ControllerParams:
    """Named parameters of the controller (seconds, Hz, degrees/second).

    Attributes
    ----------
    tick_rate : float (default: 100)
        Rate of :meth:`RobotController.tick` in the node, Hz.
    state_rate : float (default: 50)
        Rate of joint/face state publication (and of the encoder polling that feeds the watchdog), Hz.
    watchdog_timeout : float (default: 0.5)
        Seconds without a backend answer before the watchdog latches the e-stop.
    start_armed : bool (default: True)
        Arm at start-up; honoured by the mock backend only (real backends always start disarmed).
    manual_min_speed : float (default: 1.0)
        Smallest reference speed of a manual trajectory segment, degrees/second.
    manual_timeout_margin : float (default: 2.0)
        Seconds a manual trajectory may overrun its last time_from_start before it is aborted.
    world_frames : tuple of str (default: ("world",))
        Frame ids accepted for decision object positions ("" is always accepted as the world frame).
    blinker : dict or None
        ``{enabled, min_interval, max_interval, seed}`` of the built-in blinker (None: no built-in blinker).
    input_timeout : float (default: 0.0)
        Input watchdog, seconds (0: off). Once the recognizer has been heard since arming (a decision or a
        signals message, :meth:`RobotController.feed_input`), silence for longer than this stops every part and
        disarms: decisions were expected and none can come.
    """

    tick_rate: float = 100.0
    state_rate: float = 50.0
    watchdog_timeout: float = 0.5
    start_armed: bool = True
    manual_min_speed: float = 1.0
    manual_timeout_margin: float = 2.0
    world_frames: tuple = ("world",)
    blinker: dict | None = None
    input_timeout: float = 0.0


@dataclass
class _Manual:
    part: str
    segments: list  # (targets deg, speeds deg/s, t_from_start s)
    start: float
    index: int = 0


class RobotController:
    """Safe, clock-driven controller around one backend.

    Parameters
    ----------
    backend : RobotBackend
    reactions : ReactionLibrary
    envelope : dict, optional
        ``{part: {joint: [lo, hi]}}`` degrees, intersected with the robot limits.
    margin_deg : float, optional (default: 0.0)
        Distance kept from the robot limits, degrees.
    clock : Clock, optional (default: WallClock())
    params : ControllerParams, optional
    """

    def __init__(
        self,
        backend: RobotBackend,
        reactions: ReactionLibrary,
        envelope: dict | None = None,
        margin_deg: float = 0.0,
        clock: Clock | None = None,
        params: ControllerParams | None = None,
    ):
        self.backend = backend
        self.reactions = reactions
        self.clock = clock or WallClock()
        self.params = params or ControllerParams()
        self.envelope = envelope or {}
        self.margin_deg = margin_deg
        self.limits = SafetyLimits(backend.specs, self.envelope, None, margin_deg)
        self.estop_state = EStop()
        self.armed = False
        self.arm_message = "disarmed at start-up"
        self.ownership = ActuatorOwnership()
        self.executor = ReactionExecutor(self)
        self.watchdog = Watchdog(self.params.watchdog_timeout, self.clock.now())
        self._lock = threading.RLock()
        self.last_target: dict = {}
        self._manual: dict = {}
        self._event_listeners: list = []
        self._state_listeners: list = []
        self._face_listeners: list = []
        self.events: deque = deque(maxlen=2000)
        self.refusals = 0
        self.last_refusal = ""
        self._next_state = self.clock.now()
        self._prev_state: dict = {}
        self.blinker: Blinker | None = None
        self.started = False
        self.armed_once = False
        self.arm_warnings: list = []
        self._last_input: float | None = None  # clock time of the last recognizer input since arming
        self.input_watchdog_trips = 0

    # ------------------------------------------------------------------ listeners
    def add_event_listener(self, fn) -> None:
        """``fn(ReactionEvent)`` for every reaction event (started, step, done, refused, preempted, aborted)."""
        self._event_listeners.append(fn)

    def add_state_listener(self, fn) -> None:
        """``fn(JointStateSample)`` at ``state_rate`` (radians)."""
        self._state_listeners.append(fn)

    def add_face_listener(self, fn) -> None:
        """``fn(FaceState)`` at ``state_rate``."""
        self._face_listeners.append(fn)

    # ------------------------------------------------------------------ start-up
    def start(self) -> None:
        """Connect the backend, read its limits (intersected with the envelope), set up the blinker; arm the mock
        when ``start_armed``. Raises BackendError/RobotConfigError with the reason."""
        with self._lock:
            self.backend.connect()
            hw = {p: self.backend.hardware_limits(p) for p in self.backend.parts()}
            self.limits = SafetyLimits(self.backend.specs, self.envelope, hw, self.margin_deg)
            b = self.params.blinker or {}
            if b.get("enabled", False):
                self.blinker = Blinker(
                    lambda code: self.face_raw(code, Blinker.owner),
                    self.reactions.blink_closed,
                    self.reactions.blink_open,
                    self.reactions.blink_closed_time,
                    float(b.get("min_interval", 3.0)),
                    float(b.get("max_interval", 8.0)),
                    b.get("seed"),
                )
                self.ownership.register_pausable("eyelids", Blinker.owner, self.blinker.pause, self.blinker.resume)
            elif self.backend.has_external_blinker():
                self.ownership.register_pausable(
                    "eyelids", "external_blinker", self.backend.pause_blinker, self.backend.resume_blinker
                )
            now = self.clock.now()
            self.watchdog.feed(now)
            self._next_state = now
            self.started = True
            if self.params.start_armed:
                if self.backend.is_real:
                    self.arm_message = f"{self.backend.kind} backend starts disarmed (start_armed ignored)"
                    log.warning(self.arm_message)
                else:
                    self.arm()

    def close(self) -> None:
        """Stop every part (best effort; only when it was ever armed: nothing moved otherwise) and close the
        backend."""
        with self._lock:
            try:
                if self.started and self.armed_once:
                    self.backend.stop_all()
            except RobotError as e:
                log.warning("stopping at close failed: %s", e)
            self.backend.close()

    # ------------------------------------------------------------------ events
    def emit(
        self,
        kind: int,
        run=None,
        step=None,
        reason: str = "",
        detail: str = "",
        joint_names=None,
        targets_deg=None,
        target_point=None,
        decision: DecisionInput | None = None,
        part: str = "",
        step_kind: str = "",
    ) -> ReactionEvent:
        """Build, record and publish one ReactionEvent."""
        d = run.plan.decision if run is not None else decision
        ev = ReactionEvent(
            kind=kind,
            stamp=self.clock.now(),
            reaction_id=run.id if run is not None else 0,
            behaviour=d.behaviour if d else "",
            object=d.object if d else "",
            episode=d.episode if d else 0,
            step=step.name if step is not None else "",
            step_kind=step.kind if step is not None else step_kind,
            step_index=step.index if step is not None else -1,
            part=step.part if step is not None else part,
            joint_names=list(joint_names or []),
            targets_deg=[float(v) for v in (targets_deg or [])],
            target_point=tuple(float(v) for v in target_point) if target_point is not None else None,
            detail=detail,
            reason=reason,
        )
        self.events.append(ev)
        if kind in (EVENT_REFUSED, EVENT_ABORTED):
            log.warning("reaction %s %s: %s", ev.reaction_id, ev.kind_name, reason)
        for fn in self._event_listeners:
            fn(ev)
        return ev

    def _refused(self, reason: str, decision=None, part: str = "", step_kind: str = "") -> ReactionEvent:
        self.refusals += 1
        self.last_refusal = reason
        return self.emit(EVENT_REFUSED, reason=reason, decision=decision, part=part, step_kind=step_kind)

    # ------------------------------------------------------------------ guarded commands
    def _guard(self, owner: str, actuators) -> None:
        if self.estop_state.active:
            raise EStopLatched(f"e-stop latched ({self.estop_state.reason}); reset it, then arm")
        if not self.armed:
            raise NotArmed("controller is disarmed; arm it first")
        for a in actuators:
            self.ownership.check(a, owner)

    def move(self, part: str, targets, speeds, owner: str) -> None:
        """Guarded position move: targets (deg) and reference speeds (deg/s) of every joint of ``part``."""
        with self._lock:
            t = np.asarray(targets, dtype=float)
            v = np.asarray(speeds, dtype=float)
            try:
                self._guard(owner, [part])
                self.limits.check(part, t, v)
            except CommandRefused as e:
                self.refusals += 1
                self.last_refusal = e.reason
                log.warning("refused %s move for %s: %s", part, owner, e.reason)
                raise
            self.backend.move(part, t, v)
            self.last_target[part] = t.copy()

    def current_positions(self, part: str) -> np.ndarray:
        """Encoders of ``part`` (degrees): the last state sample when younger than 1.5 state periods (saves a
        round trip on real robots), else read from the backend."""
        cached = self._prev_state.get(part)
        if cached is not None and self.clock.now() - cached[0] <= 1.5 / self.params.state_rate:
            return cached[1].copy()
        return self.backend.positions(part)

    def move_posture(self, part: str, joints: dict, duration: float, owner: str, min_speed: float) -> tuple:
        """Constant-time move of the listed joints (deg) in ``duration`` s; the others keep their target.

        Speeds are ``|target - encoder| / duration`` (at least ``min_speed``) and never above the speed limit:
        a far start makes the move slower, never faster. Returns (joint names, targets deg, expected seconds).
        """
        with self._lock:
            self._guard(owner, [part])
            spec = self.backend.spec(part)
            enc = self.current_positions(part)
            base = self.last_target.get(part)
            targets = (enc if base is None else base).copy()
            for j, val in joints.items():
                targets[spec.index(j)] = float(val)
            dist = np.abs(targets - enc)
            speeds = np.minimum(np.maximum(dist / duration, min_speed), self.limits.max_speed(part))
            expected = float(np.max(dist / speeds)) if dist.size else 0.0
            self.move(part, targets, speeds, owner)
            return list(spec.joints), targets.tolist(), expected

    def face(self, part: str, emotion: str, owner: str) -> None:
        """Guarded emotion command (``leb``/``reb``/``mou``/``eli``/``all`` + emotion)."""
        with self._lock:
            self._guard(owner, _FACE_ACTUATORS.get(part, ("face",)))
            self.backend.set_face(part, emotion)

    def face_raw(self, code: str, owner: str) -> None:
        """Guarded raw face code (``S24``, ``L08``, ...)."""
        with self._lock:
            self._guard(owner, (_RAW_ACTUATOR.get(code[:1], "face"),))
            self.backend.set_face_raw(code)

    def check_gaze_point(self, point) -> None:
        """Refuse (LimitViolation) a target point (root frame, metres) that is not finite or lies outside the
        configured workspace (``reactions.gaze.workspace``); used for every reaction target, whichever backend or
        head-joint fallback does the gaze."""
        try:
            p = np.asarray(point, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise LimitViolation(f"target {point!r} is not three numbers", "gaze") from None
        if not np.all(np.isfinite(p)):
            raise LimitViolation(f"target {p.tolist()} is not finite", "gaze")
        ws = self.reactions.gaze_workspace
        if ws is not None and (np.any(p < ws[0]) or np.any(p > ws[1])):
            shown = [float(f"{v:.4g}") for v in p]
            raise LimitViolation(
                f"target {shown} m outside the workspace {ws[0].tolist()}..{ws[1].tolist()} m "
                f"(root frame, reactions.gaze.workspace)",
                "gaze",
            )

    def look_at(self, point, owner: str) -> None:
        """Guarded gaze-controller fixation of a root-frame point (metres)."""
        with self._lock:
            self._guard(owner, ("head",))
            self.check_gaze_point(point)
            self.backend.look_at(point)
            self.last_target.pop("head", None)

    def stop_part(self, part: str) -> None:
        """Stop ``part`` (never refused)."""
        with self._lock:
            self.last_target.pop(part, None)
            self.backend.stop(part)

    # ------------------------------------------------------------------ arming and e-stop
    def arm(self) -> str:
        """Arm: check position control on every part and that the backend answers. Raises EStopLatched while
        the e-stop is latched, BackendError when a part cannot be put in position mode."""
        with self._lock:
            if self.estop_state.active:
                raise EStopLatched(f"cannot arm: e-stop latched ({self.estop_state.reason}); reset first")
            self.backend.ping()
            for p in self.backend.parts():
                self.backend.ensure_position_mode(p)
            warnings = list(self.backend.prepare_stop())
            warnings += self._rest_warnings()
            self.last_target.clear()
            self._last_input = None
            self.armed = True
            self.armed_once = True
            self.arm_warnings = warnings
            self.arm_message = "armed" + ("; WARNING: " + "; ".join(warnings) if warnings else "")
            for w in warnings:
                log.warning("arm: %s", w)
            log.info("armed (%s backend)", self.backend.kind)
            return self.arm_message

    def _rest_warnings(self) -> list:
        """Joints resting outside their allowed range: a reaction commands every joint of the parts it moves
        (unlisted joints keep their position), so each such joint makes every reaction on its part refused."""
        out = []
        moved = {s.part for s in self.reactions.postures.values()}
        if self.reactions.gaze_mode != "controller":
            moved.add("head")
        for part in self.backend.parts():
            if part not in moved:
                continue
            try:
                enc = self.backend.positions(part)
            except RobotError:
                continue
            lo, hi = self.limits.lower(part), self.limits.upper(part)
            spec = self.backend.spec(part)
            used = self.reactions.joints_used(part)
            for i in np.nonzero((enc < lo - 1e-9) | (enc > hi + 1e-9))[0]:
                j = spec.joints[i]
                what = (
                    "moved by the reactions"
                    if j in used
                    else "not moved by any reaction, but commanded at its position"
                )
                out.append(
                    f"{part}.{j} rests at {enc[i]:.2f} deg outside its allowed [{lo[i]:.2f}, {hi[i]:.2f}] "
                    f"deg ({what}): every reaction moving {part} will be refused until it is homed inside "
                    f"its limits"
                )
        return out

    def disarm(self, reason: str = "disarm requested") -> str:
        """Disarm: abort the reaction and manual trajectories and stop every part."""
        with self._lock:
            was = self.armed
            self.armed = False
            self.arm_message = f"disarmed: {reason}"
            now = self.clock.now()
            self.executor.cancel(EVENT_ABORTED, f"disarmed: {reason}", now, open_eyes=False)
            self._cancel_manual(f"disarmed: {reason}")
            if was:
                try:
                    self.backend.stop_all()
                except RobotError as e:
                    log.warning("stop at disarm failed: %s", e)
            return self.arm_message

    def _stop_every_part(self) -> dict:
        """Stop each part (in parallel where the backend can); ``{part: error}`` for those not reached."""
        return self.backend.stop_parts(self.backend.parts())

    def estop(self, reason: str = "e-stop requested") -> str:
        """Latch the e-stop: stop every part at once, abort the reaction, disarm. Stays until :meth:`reset`.

        The stop is sent twice (at once, and again after any command in flight); a part counts as stopped when
        either stop was acknowledged. ``estop_state.delivered`` is False (and the message says so) when some part
        could not be reached.
        """
        self.estop_state.trigger(reason)  # first: every guarded command is refused from now on
        self.armed = False
        first = self._stop_every_part()  # fast path, does not wait for a command in flight
        with self._lock:  # any command that was in flight has been sent by now: stop again after it
            second = self._stop_every_part()
            failed = {p: f"{first[p]}; again: {second[p]}" for p in first if p in second}
            self.estop_state.delivered = not failed
            self.estop_state.undelivered = failed
            now = self.clock.now()
            self.executor.cancel(EVENT_ABORTED, f"e-stop: {reason}", now, open_eyes=False)
            self._cancel_manual(f"e-stop: {reason}", stop=False)
            self.last_target.clear()
            self.arm_message = f"disarmed by e-stop: {reason}"
        if failed:
            msg = f"e-stop latched: {self.estop_state.reason}; STOP NOT DELIVERED to " + "; ".join(
                f"{p} ({e})" for p, e in failed.items()
            )
            log.error(msg)
            return msg
        log.error("E-STOP latched: %s", reason)
        return f"e-stop latched: {self.estop_state.reason}"

    def reset(self) -> str:
        """Clear a latched e-stop; the controller stays disarmed until armed again."""
        with self._lock:
            was = self.estop_state.reset()
            self.watchdog.feed(self.clock.now())
            return "e-stop reset; arm to move" if was else "e-stop was not latched"

    # ------------------------------------------------------------------ input watchdog
    def feed_input(self, now: float | None = None) -> None:
        """The recognizer was heard (a decision or a signals message) at ``now`` (default: the clock's time)."""
        self._last_input = self.clock.now() if now is None else float(now)

    def _check_input_watchdog(self, now: float) -> None:
        timeout = self.params.input_timeout
        if timeout <= 0 or not self.armed or self._last_input is None:
            return
        silent = now - self._last_input
        if silent > timeout:
            self.input_watchdog_trips += 1
            self._last_input = None
            reason = (
                f"input watchdog: recognizer silent for {silent:.2f} s (> {timeout:.2f} s, controller.input_timeout)"
            )
            log.error(reason)
            self.disarm(reason)

    # ------------------------------------------------------------------ decisions
    @staticmethod
    def malformed(d) -> str:
        """Why ``d`` is not a well-formed DecisionInput ("" when it is)."""
        if not isinstance(d, DecisionInput):
            return f"not a decision: {type(d).__name__}"
        for name in ("behaviour", "object", "frame_id"):
            v = getattr(d, name)
            if not isinstance(v, str) or len(v) > 64:
                return f"{name} must be a string of at most 64 characters (got {repr(v)[:40]})"
        if isinstance(d.episode, bool) or not isinstance(d.episode, (int, np.integer)):
            return f"episode must be an integer (got {repr(d.episode)[:40]})"
        if d.position is not None:
            try:
                ok = len(d.position) == 3 and all(
                    isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) for v in d.position
                )
            except TypeError:
                ok = False
            if not ok:
                return f"position must be three numbers or None (got {repr(d.position)[:40]})"
        return ""

    def on_decision(self, d: DecisionInput) -> ReactionEvent:
        """React to a decision now (first commands issued before returning). Returns the started/refused event.

        A malformed decision, an unknown class, a target outside the workspace, a wrong frame, a disarmed or
        e-stopped controller: each is a ``refused`` event with the reason; nothing is sent."""
        with self._lock:
            now = self.clock.now()
            bad = self.malformed(d)
            if bad:
                return self._refused(f"malformed decision: {bad}")
            self.feed_input(now)
            if d.frame_id and d.frame_id not in self.params.world_frames:
                return self._refused(
                    f"decision position in frame {d.frame_id!r}, expected one of {list(self.params.world_frames)}", d
                )
            if self.estop_state.active:
                return self._refused(f"e-stop latched ({self.estop_state.reason})", d)
            if not self.armed:
                return self._refused("controller is disarmed", d)
            run = self.executor.run
            if run is not None:
                cur = run.plan.decision
                if self.reactions.preemption == "ignore":
                    return self._refused(
                        f"busy: reaction {run.id} ({cur.behaviour}/{cur.object}) is running "
                        f"(preemption policy: ignore)",
                        d,
                    )
                if (cur.behaviour, cur.object) == (d.behaviour, d.object):
                    return self._refused(
                        f"duplicate: reaction {run.id} for {d.behaviour}/{d.object} is already running", d
                    )
                self.executor.cancel(
                    EVENT_PREEMPTED,
                    f"preempted by decision {d.behaviour}/{d.object} (episode {d.episode})",
                    now,
                    open_eyes=True,
                )
            try:
                plan = self.reactions.plan(d, self.backend.has_gaze_controller)
                self.executor.precheck(plan)
            except (ValueError, CommandRefused) as e:
                return self._refused(str(getattr(e, "reason", e)), d)
            except RobotError as e:
                return self._refused(f"backend error: {e}", d)
            try:
                rid = self.executor.start(plan, now)
            except CommandRefused as e:
                if self.executor.run is not None:
                    self.executor.cancel(EVENT_ABORTED, e.reason, now, open_eyes=True)
                return self._refused(e.reason, d)
            except RobotError as e:
                self.executor.cancel(EVENT_ABORTED, f"backend error: {e}", now, open_eyes=True)
                return self._refused(f"backend error: {e}", d)
            return next(e for e in reversed(self.events) if e.reaction_id == rid and e.kind == EVENT_STARTED)

    def on_retraction(self, episode: int, reason: str = "no known action") -> bool:
        """The recognizer rejected ``episode`` after its decision: cancel that episode's reaction if it still runs
        (parts stopped, eyelids reopened, actuators released, ``aborted`` event). Returns True if one was cancelled."""
        with self._lock:
            run = self.executor.run
            if run is None or int(run.plan.decision.episode) != int(episode):
                return False
            self.executor.cancel(
                EVENT_ABORTED, f"retracted: {reason} (episode {episode})", self.clock.now(), open_eyes=True
            )
            return True

    # ------------------------------------------------------------------ manual trajectories
    def command_trajectory(self, part: str, joint_names, points) -> None:
        """Run a manual trajectory on ``part``: ``points`` = [(positions deg per joint name, time_from_start s)].

        Joints not named keep their target. Every point and segment speed is checked first; a refusal
        (CommandRefused with the reason, also published as a ``refused`` event) sends nothing. A new trajectory on
        the same part replaces the running one.
        """
        with self._lock:
            now = self.clock.now()
            try:
                self._guard(MANUAL, [part])
                if part not in self.backend.specs:
                    raise CommandRefused(f"unknown part {part!r} (parts: {', '.join(self.backend.parts())})", part)
                spec = self.backend.spec(part)
                try:
                    idx = [spec.index(n) for n in joint_names]
                except KeyError as e:
                    raise CommandRefused(str(e.args[0]), part) from None
                if len(set(idx)) != len(idx):
                    raise CommandRefused(f"{part}: joint names repeat", part)
                if not points:
                    raise CommandRefused(f"{part}: trajectory has no points", part)
                enc = self.backend.positions(part)
                base = self.last_target.get(part)
                base = (enc if base is None else base).copy()
                prev, prev_t, segs = enc, 0.0, []
                for k, (pos, t) in enumerate(points):
                    if len(pos) != len(idx):
                        raise CommandRefused(f"{part}: point {k} has {len(pos)} positions for {len(idx)} joints", part)
                    if not (math.isfinite(t) and t > prev_t):
                        raise CommandRefused(f"{part}: point {k} time_from_start {t} s must be > {prev_t} s", part)
                    target = base.copy()
                    target[idx] = np.asarray(pos, dtype=float)
                    speeds = np.maximum(np.abs(target - prev) / (t - prev_t), self.params.manual_min_speed)
                    try:
                        self.limits.check(part, target, speeds)
                    except LimitViolation as e:
                        raise LimitViolation(f"point {k}: {e.reason}", part) from None
                    segs.append((target, speeds, float(t)))
                    prev, prev_t, base = target, float(t), target
                self.ownership.claim(part, MANUAL)
            except CommandRefused as e:
                self._refused(e.reason, part=part, step_kind=MANUAL)
                raise
            self._manual[part] = _Manual(part, segs, now)
            self.emit(
                EVENT_STEP,
                part=part,
                step_kind=MANUAL,
                joint_names=list(spec.joints),
                targets_deg=segs[-1][0].tolist(),
                detail=f"{len(segs)} point(s), {segs[-1][2]:.3f} s",
            )
            self._manual_tick(part, now)

    def _manual_tick(self, part: str, now: float) -> None:
        m = self._manual.get(part)
        if m is None:
            return
        try:
            while m.index < len(m.segments):
                t0 = m.start + (m.segments[m.index - 1][2] if m.index > 0 else 0.0)
                if now < t0:
                    return
                target, speeds, _ = m.segments[m.index]
                self.move(part, target, speeds, MANUAL)
                m.index += 1
            t_end = m.start + m.segments[-1][2]
            if now >= t_end and self.backend.motion_done(part):
                del self._manual[part]
                self.ownership.release(part, MANUAL)
                self.emit(EVENT_DONE, part=part, step_kind=MANUAL, detail="manual trajectory done")
            elif now > t_end + self.params.manual_timeout_margin:
                self._cancel_manual_part(part, f"manual trajectory on {part} overran by {now - t_end:.2f} s")
        except RobotError as e:
            self._cancel_manual_part(part, f"manual trajectory on {part}: {getattr(e, 'reason', e)}")

    def _cancel_manual_part(self, part: str, reason: str, stop: bool = True) -> None:
        if self._manual.pop(part, None) is None:
            return
        if stop:
            try:
                self.backend.stop(part)
            except RobotError as e:
                reason += f"; stop failed: {e}"
        self.last_target.pop(part, None)
        self.ownership.release(part, MANUAL)
        self.emit(EVENT_ABORTED, part=part, step_kind=MANUAL, reason=reason)

    def _cancel_manual(self, reason: str, stop: bool = True) -> None:
        for part in list(self._manual):
            self._cancel_manual_part(part, reason, stop)

    # ------------------------------------------------------------------ loop
    def tick(self) -> None:
        """One controller cycle at the clock's time: state publication (+ watchdog), reaction, manual, blinker."""
        out_state = out_face = None
        with self._lock:
            now = self.clock.now()
            if now >= self._next_state:
                period = 1.0 / self.params.state_rate
                self._next_state = max(self._next_state + period, now)
                out_state, out_face = self._read_state(now)
            self._check_input_watchdog(now)
            if self.watchdog.expired(now) and not self.estop_state.active:
                self.estop(
                    f"watchdog: backend silent for {self.watchdog.silent_for(now):.2f} s "
                    f"(> {self.watchdog.timeout:.2f} s): {self.watchdog.last_error}"
                )
            self.executor.tick(now)
            for part in list(self._manual):
                self._manual_tick(part, now)
            if self.blinker is not None and self.armed and not self.estop_state.active:
                try:
                    self.blinker.tick(now)
                except RobotError as e:
                    log.warning("blinker: %s", getattr(e, "reason", e))
        if out_state is not None:
            for fn in self._state_listeners:
                fn(out_state)
        if out_face is not None:
            for fn in self._face_listeners:
                fn(out_face)

    def _read_state(self, now: float):
        names: list[str] = []
        pos: list[float] = []
        vel: list[float] = []
        try:
            for part in self.backend.parts():
                p = self.backend.positions(part)
                v = self.backend.velocities(part)
                if v is None:
                    prev = self._prev_state.get(part)
                    v = np.zeros_like(p) if prev is None or now <= prev[0] else (p - prev[1]) / (now - prev[0])
                self._prev_state[part] = (now, p)
                names.extend(self.backend.spec(part).joints)
                pos.extend(np.radians(p).tolist())
                vel.extend(np.radians(v).tolist())
            face = self.backend.face_state()
        except BackendUnavailable as e:
            self.watchdog.last_error = str(e)
            return None, None
        except RobotError as e:
            self.watchdog.last_error = str(e)
            return None, None
        self.watchdog.feed(now)
        face = face.copy() if isinstance(face, FaceState) else FaceState()
        face.eyelids_owner = self.ownership.owner("eyelids") or ""
        return JointStateSample(now, names, pos, vel), face

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        """Snapshot for diagnostics: armed, e-stop, watchdog, reaction, owners, refusals, limit sources."""
        with self._lock:
            now = self.clock.now()
            run = self.executor.run
            return {
                "backend": self.backend.kind,
                "armed": self.armed,
                "arm_message": self.arm_message,
                "estop": self.estop_state.active,
                "estop_reason": self.estop_state.reason,
                "estop_delivered": self.estop_state.delivered,
                "estop_undelivered": dict(self.estop_state.undelivered),
                "arm_warnings": list(self.arm_warnings),
                "watchdog_silent_s": round(self.watchdog.silent_for(now), 3),
                "watchdog_last_error": self.watchdog.last_error,
                "reaction": ""
                if run is None
                else f"{run.id} {run.plan.decision.behaviour}/{run.plan.decision.object} step {run.index}",
                "owners": self.ownership.snapshot(),
                "manual": sorted(self._manual),
                "refusals": self.refusals,
                "input_timeout": self.params.input_timeout,
                "input_silent_s": (None if self._last_input is None else round(now - self._last_input, 3)),
                "input_watchdog_trips": self.input_watchdog_trips,
                "last_refusal": self.last_refusal,
                "limits_source": dict(self.limits.source),
                "preemption": self.reactions.preemption,
            }


__all__ = ["RobotController", "ControllerParams", "MANUAL", "EVENT_PREEMPTED"]
