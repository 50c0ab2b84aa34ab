"""Reaction executor: runs a :class:`~dmp_recognition.robot.reactions.ReactionPlan` step by step on the clock.

The executor is driven by :meth:`ReactionExecutor.tick` (the controller's loop) and issues the first commands
synchronously in :meth:`ReactionExecutor.start`, so the first robot command leaves within the decision callback.
Every command goes through the controller's guarded methods (arming, e-stop, limits, ownership). A refusal or a
backend error aborts the reaction: the parts it moved are stopped and an event gives the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dmp_recognition.robot.errors import CommandRefused, LimitViolation, RobotError
from dmp_recognition.robot.model import (
    EVENT_ABORTED,
    EVENT_DONE,
    EVENT_PREEMPTED,
    EVENT_STARTED,
    EVENT_STEP,
    HEAD,
)
from dmp_recognition.robot.reactions import PlannedStep, ReactionPlan

OWNER = "reaction"
_FACE_ACTUATOR = {
    "leb": ("eyebrows",),
    "reb": ("eyebrows",),
    "mou": ("mouth",),
    "eli": ("eyelids",),
    "all": ("eyebrows", "mouth", "eyelids"),
}


@dataclass
class _Run:
    id: int
    plan: ReactionPlan
    started: float
    index: int = 0
    waiting: PlannedStep | None = None
    step_started: float = 0.0
    deadline: float = 0.0
    blink_open_at: float | None = None
    blink_code_open: str = ""
    claimed: set = field(default_factory=set)
    moved_parts: set = field(default_factory=set)
    part_deadline: dict = field(default_factory=dict)  # part -> latest time its last move must be done


def actuators_of(plan: ReactionPlan) -> set:
    """Actuators a plan needs for its whole duration (the eyelids are claimed only around the blink)."""
    out = set()
    for s in plan.steps:
        if s.kind == "posture":
            out.add(s.part)
        elif s.kind == "gaze":
            out.add(HEAD)
        elif s.kind == "expression":
            for p, _ in s.face:
                out.update(a for a in _FACE_ACTUATOR[p] if a != "eyelids")
    return out


class ReactionExecutor:
    """Runs at most one reaction at a time on a :class:`~dmp_recognition.robot.controller.RobotController`."""

    def __init__(self, ctl) -> None:
        self.ctl = ctl
        self.run: _Run | None = None
        self._next_id = 1

    @property
    def busy(self) -> bool:
        """True while a reaction runs."""
        return self.run is not None

    # ------------------------------------------------------------------ checks
    def precheck(self, plan: ReactionPlan) -> None:
        """Refuse (LimitViolation) a plan any of whose keyframes lies outside the allowed ranges; sends nothing.

        Each posture is checked as the full joint vector it will command: listed joints from the keyframe, the
        others from the previous keyframe of that part, else the current target or encoders.
        """
        ctl = self.ctl
        try:
            ctl.check_gaze_point(plan.target_root)  # the reaction's target, whatever does the gaze
        except LimitViolation as e:
            raise LimitViolation(f"{plan.target_source} {e.reason}", "gaze") from None
        base: dict = {}
        for s in plan.steps:
            if s.kind == "posture":
                spec = ctl.backend.spec(s.part)
                if s.part not in base:
                    last = ctl.last_target.get(s.part)
                    base[s.part] = (ctl.current_positions(s.part) if last is None else last).copy()
                vec = base[s.part].copy()
                for j, v in s.joints.items():
                    vec[spec.index(j)] = v
                try:
                    ctl.limits.check(s.part, vec)
                    if s.point is not None:
                        ctl.check_gaze_point(s.point)
                except LimitViolation as e:
                    raise LimitViolation(f"step {s.name}: {e.reason}", s.part) from None
                base[s.part] = vec
            elif s.kind == "gaze":
                ctl.check_gaze_point(s.point)

    # ------------------------------------------------------------------ lifecycle
    def start(self, plan: ReactionPlan, now: float) -> int:
        """Start ``plan`` (claims its actuators, issues the first steps at once) and return its reaction id."""
        run = _Run(self._next_id, plan, now)
        self._next_id += 1
        own = self.ctl.ownership
        try:
            for a in sorted(actuators_of(plan)):
                own.claim(a, OWNER)
                run.claimed.add(a)
        except CommandRefused:
            self._release(run)
            raise
        self.run = run
        self.ctl.emit(
            EVENT_STARTED,
            run=run,
            detail=f"side {plan.side}, gesture {' '.join(plan.gesture)}, target from {plan.target_source}",
            target_point=plan.target_root,
        )
        self._advance(now)
        return run.id

    def cancel(self, kind: int, reason: str, now: float, open_eyes: bool) -> None:
        """Stop the current reaction: stop the parts it moved, optionally reopen the eyelids, release, report."""
        run = self.run
        if run is None:
            return
        self.run = None
        for part in sorted(run.moved_parts):
            try:
                self.ctl.stop_part(part)
            except RobotError as e:
                reason += f"; stopping {part} failed: {e}"
        if run.blink_open_at is not None and open_eyes:
            try:
                self.ctl.face_raw(run.blink_code_open, OWNER)
            except RobotError as e:
                reason += f"; reopening eyelids failed: {e}"
        self._release(run)
        self.ctl.emit(kind, run=run, reason=reason)

    def _release(self, run: _Run) -> None:
        for a in sorted(run.claimed):
            self.ctl.ownership.release(a, OWNER)
        run.claimed.clear()

    # ------------------------------------------------------------------ stepping
    def tick(self, now: float) -> None:
        """Advance the current reaction to ``now``."""
        run = self.run
        if run is None:
            return
        try:
            if run.blink_open_at is not None and now >= run.blink_open_at:
                self.ctl.face_raw(run.blink_code_open, OWNER)
                run.blink_open_at = None
                self.ctl.ownership.release("eyelids", OWNER)
                run.claimed.discard("eyelids")
            if run.waiting is not None:
                if not self._complete(run, run.waiting, now):
                    if now > run.deadline:
                        s = run.waiting
                        self.cancel(
                            EVENT_ABORTED,
                            f"step {s.name}: {s.part or s.kind} not done within "
                            f"{run.deadline - run.step_started:.2f} s",
                            now,
                            open_eyes=True,
                        )
                    return
                run.waiting = None
                run.index += 1
            self._advance(now)
        except RobotError as e:  # eyelids a blink closed are reopened (the face may still answer)
            self.cancel(EVENT_ABORTED, str(getattr(e, "reason", e)), now, open_eyes=True)

    def _complete(self, run: _Run, s: PlannedStep, now: float) -> bool:
        if s.kind == "posture":
            return now - run.step_started >= self.ctl.reactions.done_grace and self.ctl.backend.motion_done(s.part)
        if s.kind == "blink":
            return run.blink_open_at is None
        if s.kind in ("hold", "gaze"):
            return now - run.step_started >= s.duration
        return True

    def _advance(self, now: float) -> None:
        run = self.run
        while run is not None and run.waiting is None and run.index < len(run.plan.steps):
            s = run.plan.steps[run.index]
            expected = self._start_step(run, s, now)
            lib = self.ctl.reactions
            if s.kind == "posture":
                run.part_deadline[s.part] = now + expected * lib.timeout_factor + lib.timeout_margin
            if s.wait and s.kind not in ("expression", "face_raw"):
                run.waiting = s
                run.step_started = now
                run.deadline = now + expected * lib.timeout_factor + lib.timeout_margin
            else:
                run.index += 1
        if run is not None and run.waiting is None and run.index >= len(run.plan.steps) and run.blink_open_at is None:
            # every part this reaction moved must have arrived before it is done
            for part, deadline in run.part_deadline.items():
                if not self.ctl.backend.motion_done(part):
                    if now > deadline:
                        self.cancel(EVENT_ABORTED, f"{part} did not finish its last move in time", now, open_eyes=True)
                    return
            self.run = None
            self._release(run)
            self.ctl.emit(EVENT_DONE, run=run, detail=f"{now - run.started:.3f} s")

    def _start_step(self, run: _Run, s: PlannedStep, now: float) -> float:
        """Issue the commands of step ``s``; returns its expected duration in seconds."""
        ctl = self.ctl
        if s.kind == "expression":
            for p, e in s.face:
                ctl.face(p, e, OWNER)
            ctl.emit(EVENT_STEP, run=run, step=s, detail=", ".join(f"{p} {e}" for p, e in s.face))
            return 0.0
        if s.kind == "face_raw":
            for c in s.face:
                ctl.face_raw(c, OWNER)
            ctl.emit(EVENT_STEP, run=run, step=s, detail=" ".join(s.face))
            return 0.0
        if s.kind == "blink":
            if "eyelids" not in run.claimed:
                ctl.ownership.claim("eyelids", OWNER)
                run.claimed.add("eyelids")
            ctl.face_raw(s.face[0], OWNER)
            run.blink_open_at = now + s.duration
            run.blink_code_open = s.face[1]
            ctl.emit(
                EVENT_STEP, run=run, step=s, detail=f"eyelids {s.face[0]} for {s.duration:.3f} s, then {s.face[1]}"
            )
            return s.duration
        if s.kind == "posture":
            names, targets, duration = ctl.move_posture(s.part, s.joints, s.duration, OWNER, ctl.reactions.min_speed)
            run.moved_parts.add(s.part)
            ctl.emit(EVENT_STEP, run=run, step=s, joint_names=names, targets_deg=targets, target_point=s.point)
            return duration
        if s.kind == "gaze":
            ctl.look_at(s.point, OWNER)
            run.moved_parts.add(HEAD)
            ctl.emit(EVENT_STEP, run=run, step=s, target_point=s.point)
            return s.duration
        if s.kind == "hold":
            ctl.emit(EVENT_STEP, run=run, step=s, detail=f"{s.duration:.3f} s")
            return s.duration
        raise RobotError(f"unknown step kind {s.kind!r}")


__all__ = ["ReactionExecutor", "OWNER", "EVENT_PREEMPTED"]
