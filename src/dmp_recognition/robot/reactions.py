"""Reactions as data (config/reactions.yaml): expressions, blink, gaze, named postures (keyframes with durations),
the counter-action mapping and the step sequence, and the planner that turns a decision into concrete steps.

Paper section 6: on a decision the robot at once raises its eyebrows and blinks, turns its head to the predicted
object and makes a hand-coded counter action, bringing its hand to the side of the object opposite to the one the
human approaches from. Joint values in degrees, durations in seconds, points in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dmp_recognition.robot.errors import RobotConfigError
from dmp_recognition.robot.model import FACE_EMOTIONS, FACE_PARTS, HEAD, DecisionInput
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


def _require(cfg: dict, key: str, where: str):
    if key not in cfg:
        raise RobotConfigError(f"{where}: missing key {key!r}")
    return cfg[key]


def _float(v, where: str, positive: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise RobotConfigError(f"{where}: expected a number, got {v!r}") from None
    if not np.isfinite(f) or (positive and f <= 0):
        raise RobotConfigError(f"{where}: expected a {'positive ' if positive else ''}finite number, got {v!r}")
    return f


class ReactionLibrary:
    """Validated reaction configuration and the planner (decision -> steps).

    Parameters
    ----------
    cfg : dict
        Content of config/reactions.yaml (see that file for every key).
    specs : dict of str to PartSpec
        Parts and joint names (to validate the postures).
    transform : RootTransform
        World (mocap) -> robot root frame.
    """

    def __init__(self, cfg: dict, specs: dict, transform: RootTransform):
        if not isinstance(cfg, dict):
            raise RobotConfigError("reactions: expected a mapping")
        self.specs = specs
        self.transform = transform
        self.preemption = cfg.get("preemption", "preempt")
        if self.preemption not in PREEMPTION_POLICIES:
            raise RobotConfigError(f"reactions.preemption: {self.preemption!r} not in {PREEMPTION_POLICIES}")
        self.expressions = self._load_expressions(cfg.get("expressions") or {})
        b = cfg.get("blink") or {}
        self.blink_closed = str(b.get("closed", "S24"))
        self.blink_open = str(b.get("open", "S48"))
        self.blink_closed_time = _float(b.get("closed_time", 0.12), "reactions.blink.closed_time", positive=True)
        self.postures = self._load_postures(_require(cfg, "postures", "reactions"))
        self._load_gaze(cfg.get("gaze") or {})
        self._load_counter_action(_require(cfg, "counter_action", "reactions"))
        self.sequence = self._load_sequence(_require(cfg, "sequence", "reactions"))
        m = cfg.get("motion") or {}
        self.timeout_factor = _float(m.get("timeout_factor", 1.5), "reactions.motion.timeout_factor", True)
        self.timeout_margin = _float(m.get("timeout_margin", 1.0), "reactions.motion.timeout_margin")
        self.min_speed = _float(m.get("min_speed", 1.0), "reactions.motion.min_speed", True)
        self.done_grace = _float(m.get("done_grace", 0.05), "reactions.motion.done_grace")

    # ------------------------------------------------------------------ loading
    def _load_expressions(self, cfg: dict) -> dict:
        out = {}
        for name, cmds in cfg.items():
            items = list(cmds.items()) if isinstance(cmds, dict) else [tuple(c) for c in cmds]
            for part, emo in items:
                if part not in FACE_PARTS or emo not in FACE_EMOTIONS:
                    raise RobotConfigError(f"reactions.expressions.{name}: unknown face part/emotion {part!r} "
                                           f"{emo!r} (parts {FACE_PARTS}, emotions {FACE_EMOTIONS})")
            out[name] = [(str(p), str(e)) for p, e in items]
        return out

    def _load_postures(self, cfg: dict) -> dict:
        out = {}
        for name, p in cfg.items():
            where = f"reactions.postures.{name}"
            part = _require(p, "part", where)
            if part not in self.specs:
                raise RobotConfigError(f"{where}.part: unknown part {part!r} (parts: {', '.join(self.specs)})")
            joints = {}
            for j, v in (_require(p, "joints", where) or {}).items():
                if j not in self.specs[part].joints:
                    raise RobotConfigError(f"{where}.joints: {part} has no joint {j!r}")
                joints[j] = _float(v, f"{where}.joints.{j}")
            out[name] = Posture(name, part, joints, _float(_require(p, "duration", where), f"{where}.duration",
                                                           positive=True))
        return out

    def _load_gaze(self, g: dict) -> None:
        self.gaze_mode = g.get("mode", "auto")
        if self.gaze_mode not in GAZE_MODES:
            raise RobotConfigError(f"reactions.gaze.mode: {self.gaze_mode!r} not in {GAZE_MODES}")
        self.gaze_duration = _float(g.get("duration", 0.6), "reactions.gaze.duration", positive=True)
        self.gaze_settle = _float(g.get("settle_time", 0.8), "reactions.gaze.settle_time", positive=True)
        self.neck_origin = tuple(float(v) for v in g.get("neck_origin", (0.0, 0.0, 0.0)))
        self.yaw_sign = _float(g.get("yaw_sign", 1.0), "reactions.gaze.yaw_sign")
        self.pitch_sign = _float(g.get("pitch_sign", 1.0), "reactions.gaze.pitch_sign")
        self.gaze_fixed = {}
        for j, v in (g.get("fixed") or {}).items():
            if HEAD not in self.specs or j not in self.specs[HEAD].joints:
                raise RobotConfigError(f"reactions.gaze.fixed: head has no joint {j!r}")
            self.gaze_fixed[j] = _float(v, f"reactions.gaze.fixed.{j}")
        self.fallback_targets = {k: tuple(float(x) for x in v) for k, v in (g.get("fallback_targets") or {}).items()}
        ws = g.get("workspace")
        self.gaze_workspace = None if ws is None else (np.asarray(ws["min"], float), np.asarray(ws["max"], float))

    def _load_counter_action(self, c: dict) -> None:
        self.side_of_behaviour = dict(_require(c, "side", "reactions.counter_action"))
        self.gestures = {}
        for obj, sides in _require(c, "gestures", "reactions.counter_action").items():
            self.gestures[obj] = {}
            for side, names in sides.items():
                names = [names] if isinstance(names, str) else list(names)
                for n in names:
                    if n not in self.postures:
                        raise RobotConfigError(f"reactions.counter_action.gestures.{obj}.{side}: unknown posture "
                                               f"{n!r}")
                self.gestures[obj][side] = names
        for beh, side in self.side_of_behaviour.items():
            for obj, sides in self.gestures.items():
                if side not in sides:
                    raise RobotConfigError(f"reactions.counter_action: behaviour {beh} maps to side {side!r} but "
                                           f"object {obj} has no gesture for it")

    def _load_sequence(self, seq: list) -> list:
        out = []
        for i, s in enumerate(seq):
            where = f"reactions.sequence[{i}]"
            kind = _require(s, "do", where)
            if kind not in STEP_KINDS:
                raise RobotConfigError(f"{where}.do: {kind!r} not in {STEP_KINDS}")
            if kind == "expression" and s.get("expression") not in self.expressions:
                raise RobotConfigError(f"{where}: unknown expression {s.get('expression')!r}")
            if kind == "posture" and s.get("posture") not in self.postures:
                raise RobotConfigError(f"{where}: unknown posture {s.get('posture')!r}")
            if kind == "hold":
                _float(_require(s, "duration", where), f"{where}.duration", positive=True)
            out.append(dict(s, name=s.get("name", f"{kind}_{i}")))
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
                add(name=name, kind="expression", part="face", face=list(self.expressions[s["expression"]]),
                    wait=wait)
            elif kind == "face_raw":
                add(name=name, kind="face_raw", part="face", face=[str(c) for c in s.get("codes", [])], wait=wait)
            elif kind == "blink":
                add(name=name, kind="blink", part="face", duration=self.blink_closed_time,
                    face=[self.blink_closed, self.blink_open], wait=bool(s.get("wait", False)))
            elif kind == "gaze":
                if s.get("target", "object") != "object":
                    raise ValueError(f"gaze step {name}: only target 'object' is supported")
                if controller:
                    add(name=name, kind="gaze", part="gaze", point=target, duration=self.gaze_settle, wait=wait)
                else:
                    add(name=name, kind="posture", part=HEAD, joints=self.head_joints_for(target),
                        duration=self.gaze_duration, point=target, wait=wait)
            elif kind in ("posture", "counter_action"):
                names = [s["posture"]] if kind == "posture" else gesture
                for k, pname in enumerate(names):
                    p = self.postures[pname]
                    label = name if kind == "posture" else f"{name}:{pname}"
                    last = k == len(names) - 1
                    add(name=label, kind="posture", part=p.part, joints=dict(p.joints), duration=p.duration,
                        wait=wait if last else True)
            elif kind == "hold":
                add(name=name, kind="hold", duration=float(s["duration"]), wait=True)
        return ReactionPlan(d, steps, side, list(gesture), target, source)
