"""Reactions as data (config/reactions.yaml): expressions, blink, gaze, named postures (keyframes with durations),
the counter-action mapping and the step sequence, and the planner that turns a decision into concrete steps.

Paper section 6: on a decision the robot at once raises its eyebrows and blinks, turns its head to the predicted
object and makes a hand-coded counter action, bringing its hand to the side of the object opposite to the one the
human approaches from. Joint values in degrees, durations in seconds, points in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition.robot.errors import RobotConfigError
from dmp_recognition.robot.model import HEAD, DecisionInput
from dmp_recognition.robot.transform import RootTransform, head_angles_for_point

STEP_KINDS = ("expression", "blink", "gaze", "posture", "counter_action", "hold", "face_raw")
PREEMPTION_POLICIES = ("ignore", "preempt")
GAZE_MODES = ("auto", "head_joints", "controller")


@dataclass
class Posture:
    """A named keyframe: joint targets of one part reached in ``duration`` seconds (constant-time move).

    Attributes
    ----------
    name : str
    part : str
    joints : dict of str to float
        Targets, degrees; joints not listed keep their current target.
    duration : float
        Seconds.
    """

    name: str
    part: str
    joints: dict
    duration: float


@dataclass
class PlannedStep:
    """One concrete step of a reaction.

    Attributes
    ----------
    index : int
    name : str
    kind : str
        ``expression``, ``blink``, ``gaze`` (controller), ``posture`` (joint keyframe), ``hold``, ``face_raw``.
    part : str
        ``face``, ``gaze``, ``head``, ``right_arm`` or ``""``.
    joints : dict
        Joint targets, degrees (posture steps).
    duration : float
        Seconds (postures: move time; hold: hold time; blink: closed time).
    wait : bool
        The sequence waits for this step to complete before starting the next one.
    face : list of (str, str)
        Face commands (part, emotion) of an expression step; raw codes for ``face_raw``.
    point : tuple or None
        Gaze target, root frame, metres.
    """

    index: int
    name: str
    kind: str
    part: str = ""
    joints: dict = field(default_factory=dict)
    duration: float = 0.0
    wait: bool = True
    face: list = field(default_factory=list)
    point: tuple | None = None


@dataclass
class ReactionPlan:
    """Steps answering one decision, in order."""

    decision: DecisionInput
    steps: list
    side: str
    gesture: list
    target_root: tuple
    target_source: str


class ReactionLibrary:
    """Validated reaction configuration and the planner (decision -> steps).

    Parameters
    ----------
    cfg : ReactionsConfig or dict
        Content of config/reactions.yaml (see :class:`~dmp_recognition.robot.config_schema.ReactionsConfig`; a
        mapping is validated first).
    specs : dict of str to PartSpec
        Parts and joint names (to validate the postures).
    transform : RootTransform
        World (mocap) -> robot root frame.
    """

    def __init__(self, cfg, specs: dict, transform: RootTransform):
        from dmp_recognition.robot.config import reactions_config

        rx = reactions_config(cfg)
        self.config = rx
        self.specs = specs
        self.transform = transform
        self.preemption = rx.preemption
        self.expressions = {name: [(str(p), str(e)) for p, e in cmds.items()] for name, cmds in rx.expressions.items()}
        self.blink_closed = rx.blink.closed
        self.blink_open = rx.blink.open
        self.blink_closed_time = rx.blink.closed_time
        self.postures = self._load_postures(rx.postures)
        self._load_gaze(rx.gaze)
        self._load_counter_action(rx.counter_action)
        self.sequence = self._load_sequence(rx.sequence)
        m = rx.motion
        self.timeout_factor = m.timeout_factor
        self.timeout_margin = m.timeout_margin
        self.min_speed = m.min_speed
        self.done_grace = m.done_grace

    # ------------------------------------------------------------------ loading
    def _load_postures(self, cfg: dict) -> dict:
        out = {}
        for name, p in cfg.items():
            where = f"reactions.postures.{name}"
            if p.part not in self.specs:
                raise RobotConfigError(f"{where}.part", f"unknown part {p.part!r} (parts: {', '.join(self.specs)})")
            for j in p.joints:
                if j not in self.specs[p.part].joints:
                    raise RobotConfigError(f"{where}.joints.{j}", f"{p.part} has no joint {j!r}")
            out[name] = Posture(name, p.part, {j: float(v) for j, v in p.joints.items()}, float(p.duration))
        return out

    def _load_gaze(self, g) -> None:
        self.gaze_mode = g.mode
        self.gaze_duration = g.duration
        self.gaze_settle = g.settle_time
        self.neck_origin = tuple(float(v) for v in g.neck_origin)
        self.yaw_sign = float(g.yaw_sign)
        self.pitch_sign = float(g.pitch_sign)
        self.gaze_fixed = {}
        for j, v in g.fixed.items():
            if HEAD not in self.specs or j not in self.specs[HEAD].joints:
                raise RobotConfigError(f"reactions.gaze.fixed.{j}", f"head has no joint {j!r}")
            self.gaze_fixed[j] = float(v)
        self.fallback_targets = {k: tuple(float(x) for x in v) for k, v in g.fallback_targets.items()}
        ws = g.workspace
        self.gaze_workspace = (np.asarray(ws.min, float), np.asarray(ws.max, float))

    def _load_counter_action(self, c) -> None:
        self.side_of_behaviour = dict(c.side)
        self.gestures: dict[str, dict[str, list[str]]] = {}
        for obj, sides in c.gestures.items():
            self.gestures[obj] = {}
            for side, names in sides.items():
                for n in names:
                    if n not in self.postures:
                        raise RobotConfigError(
                            f"reactions.counter_action.gestures.{obj}.{side}", f"unknown posture {n!r}"
                        )
                self.gestures[obj][side] = list(names)
        for beh, side in self.side_of_behaviour.items():
            for obj, sides in self.gestures.items():
                if side not in sides:
                    raise RobotConfigError(
                        f"reactions.counter_action.side.{beh}",
                        f"maps to side {side!r} but object {obj} has no gesture for it",
                    )

    def _load_sequence(self, seq: list) -> list:
        out = []
        for i, s in enumerate(seq):
            where = f"reactions.sequence.{i}"
            if s.do == "expression" and s.expression not in self.expressions:
                raise RobotConfigError(f"{where}.expression", f"unknown expression {s.expression!r}")
            if s.do == "posture" and s.posture not in self.postures:
                raise RobotConfigError(f"{where}.posture", f"unknown posture {s.posture!r}")
            d = {k: v for k, v in dataclasses.asdict(s).items() if v is not None}
            d["name"] = s.name or f"{s.do}_{i}"
            out.append(d)
        return out

    def joints_used(self, part: str) -> set:
        """Joints of ``part`` that some posture (or the head-joint gaze) sets explicitly."""
        out = {j for p in self.postures.values() if p.part == part for j in p.joints}
        if part == HEAD:
            out |= set(self.gaze_fixed) | {"neck_yaw", "neck_pitch"}
        return out

    @property
    def behaviours(self) -> tuple:
        """Behaviours with a configured side."""
        return tuple(self.side_of_behaviour)

    @property
    def objects(self) -> tuple:
        """Objects with configured gestures."""
        return tuple(self.gestures)

    # ------------------------------------------------------------------ planning
    def gaze_target(self, d: DecisionInput) -> tuple:
        """Root-frame gaze target (metres) of a decision and where it came from (``decision`` or ``fallback``)."""
        if d.position_valid():
            return tuple(float(v) for v in self.transform.world_to_root(d.position)), "decision"
        if d.object in self.fallback_targets:
            return self.fallback_targets[d.object], "fallback"
        raise ValueError(f"decision for {d.object} has no valid object position and no fallback target")

    def head_joints_for(self, point) -> dict:
        """Head joint targets (degrees) that look at a root-frame point (neck yaw/pitch + fixed joints)."""
        yaw, pitch = head_angles_for_point(point, self.neck_origin, self.yaw_sign, self.pitch_sign)
        return dict(self.gaze_fixed, neck_yaw=yaw, neck_pitch=pitch)

    def plan(self, d: DecisionInput, use_gaze_controller: bool) -> ReactionPlan:
        """Concrete steps for decision ``d``; ValueError names an unknown behaviour/object or missing target."""
        if d.behaviour not in self.side_of_behaviour:
            raise ValueError(f"unknown behaviour {d.behaviour!r} (configured: {', '.join(self.behaviours)})")
        if d.object not in self.gestures:
            raise ValueError(f"unknown object {d.object!r} (configured: {', '.join(self.objects)})")
        side = self.side_of_behaviour[d.behaviour]
        gesture = self.gestures[d.object][side]
        target, source = self.gaze_target(d)
        controller = self.gaze_mode == "controller" or (self.gaze_mode == "auto" and use_gaze_controller)
        steps: list = []

        def add(**kw):
            steps.append(PlannedStep(index=len(steps), **kw))

        for s in self.sequence:
            kind, name, wait = s["do"], s["name"], bool(s.get("wait", True))
            if kind == "expression":
                add(name=name, kind="expression", part="face", face=list(self.expressions[s["expression"]]), wait=wait)
            elif kind == "face_raw":
                add(name=name, kind="face_raw", part="face", face=[str(c) for c in s.get("codes", [])], wait=wait)
            elif kind == "blink":
                add(
                    name=name,
                    kind="blink",
                    part="face",
                    duration=self.blink_closed_time,
                    face=[self.blink_closed, self.blink_open],
                    wait=bool(s.get("wait", False)),
                )
            elif kind == "gaze":
                if s.get("target", "object") != "object":
                    raise ValueError(f"gaze step {name}: only target 'object' is supported")
                if controller:
                    add(name=name, kind="gaze", part="gaze", point=target, duration=self.gaze_settle, wait=wait)
                else:
                    add(
                        name=name,
                        kind="posture",
                        part=HEAD,
                        joints=self.head_joints_for(target),
                        duration=self.gaze_duration,
                        point=target,
                        wait=wait,
                    )
            elif kind in ("posture", "counter_action"):
                names = [s["posture"]] if kind == "posture" else gesture
                for k, pname in enumerate(names):
                    p = self.postures[pname]
                    label = name if kind == "posture" else f"{name}:{pname}"
                    last = k == len(names) - 1
                    add(
                        name=label,
                        kind="posture",
                        part=p.part,
                        joints=dict(p.joints),
                        duration=p.duration,
                        wait=wait if last else True,
                    )
            elif kind == "hold":
                add(name=name, kind="hold", duration=float(s["duration"]), wait=True)
        return ReactionPlan(d, steps, side, list(gesture), target, source)
