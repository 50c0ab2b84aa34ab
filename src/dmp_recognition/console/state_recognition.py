"""Console state of the recognition panel: signals, episodes, decisions (a part of
:class:`~dmp_recognition.console.state.ConsoleState`).

Percent of motion at decision time
----------------------------------
The paper reports *when* a decision is made as the percentage of the (trimmed) motion observed. Online, the
length of the motion is only known when it ends. The console therefore shows the decision time since motion
onset (``Decision.latency``) at once, and fills in the percentage when the episode ends at rest:

    motion duration ~= elapsed time of the episode's last signals - rest_duration
    percent = 100 * latency / motion duration (at most 100)

where ``rest_duration`` is the recognizer's ``segmentation/rest_duration`` (the rest that ends an episode; read
from the parameter server when possible, else ``episodes.rest_duration`` of ``config/console.yaml``). An
episode ended by the maximum duration or by a reset has no known motion length: its percentage stays unknown.
"""

from __future__ import annotations

import math

from dmp_recognition.console.views import (
    ACTIVE_STATES,
    MAX_EPISODE_SLACK_S,
    SIGNAL_STATES,
    BarView,
    DecisionView,
    PanelState,
    _count,
)


class RecognitionPanel(PanelState):
    """Recognition panel: signals, episodes, decisions (part of :class:`ConsoleState`: its lock, clocks,
    counters and views are set up there)."""

    # ------------------------------------------------------------------ recognition
    def on_signals(self, msg) -> None:
        """A ``dmp_recognition/RecognitionSignals`` (``~signals``, one per processed frame)."""
        now = self.clock()
        with self._lock:
            r = self.recognition
            _count(self._signal_rate, now, self._last_signal_mono, self.stale_after)
            self._last_signal_mono = now
            r.messages += 1
            state = SIGNAL_STATES.get(int(msg.state), f"state {msg.state}")
            episode = int(msg.episode)
            was_live = r.bars_live
            r.mode = msg.mode or r.mode
            if state in ACTIVE_STATES:
                if self._active_episode is not None and episode != self._active_episode:
                    self._end_episode("missed end")
                if self._active_episode is None:
                    self._active_episode = episode
                    self._reset_requested = False
                    d = r.decision
                    # joined an episode that had already decided (console started or reconnected mid-episode)
                    self._joined_decided = state == "DECIDED" and (d is None or d.episode != episode)
                self._last_elapsed = max(float(msg.elapsed), 0.0)
                r.elapsed, r.frames = float(msg.elapsed), int(msg.frames)
                if msg.signals:
                    errs = list(msg.cumulative_errors)
                    r.bars = [
                        BarView(b, o, float(s), float(errs[k]) if k < len(errs) else math.nan)
                        for k, (b, o, s) in enumerate(zip(msg.behaviours, msg.objects, msg.signals))
                    ]
                    r.bars_episode, r.bars_live = episode, True
            else:
                if self._active_episode is not None:
                    if state == "REJECTED":
                        self._last_elapsed = max(self._last_elapsed, float(msg.elapsed))
                        if msg.signals:
                            r.bars = [
                                BarView(b, o, float(s)) for b, o, s in zip(msg.behaviours, msg.objects, msg.signals)
                            ]
                    self._end_episode("rejected" if state == "REJECTED" else "rest")
                r.bars_live = False
            shown = (episode, state, r.bars_live)
            if state in ACTIVE_STATES or shown != (r.episode, r.state, was_live):
                self._touch("recognition")  # an idle frame that changes nothing shown waits for the periodic redraw
            r.episode, r.state = episode, state

    def _end_episode(self, how: str) -> None:
        r = self.recognition
        ep = self._active_episode
        self._active_episode = None
        last = self._last_elapsed
        d = r.decision if r.decision is not None and r.decision.episode == ep else None
        if self._reset_requested:
            reason = "reset"
        elif last >= self.max_episode_duration - MAX_EPISODE_SLACK_S:
            reason = "max duration"
        elif how == "missed end":
            reason = "unknown (end not seen)"
        else:
            reason = "rest"
        self._reset_requested = False
        motion = last - self.rest_duration
        if d is None and self._joined_decided:
            r.last_episode = f"episode {ep}: decided before the console saw its decision ({reason})"
            self.log(
                "info",
                "recognizer",
                f"episode {ep} ended ({reason}); its decision was made before the console connected",
            )
            return
        if d is None:
            r.last_episode = f"episode {ep}: no decision ({reason}, {last:.2f} s)"
            self.log(
                "warn", "recognizer", f"episode {ep} ended without a decision ({reason}, {last:.2f} s after onset)"
            )
            return
        d.end_reason = reason
        if how == "rejected":  # the recognizer rejected the episode after deciding (rest check): retracted
            d.status, d.end_reason = "retracted", "no known action"
            r.last_episode = f"episode {ep}: {d.behaviour}/{d.object} RETRACTED: no known action"
            self.log(
                "warn",
                "recognizer",
                f"episode {ep} ended rejected: its decision {d.behaviour} on {d.object} is retracted (no known action)",
            )
            return
        if reason == "rest" and motion > 0:
            d.motion_duration = motion
            d.percent = min(100.0, 100.0 * d.latency / motion)
            d.status = "final"
            r.last_episode = (
                f"episode {ep}: {d.behaviour}/{d.object} at {d.latency:.2f} s = {d.percent:.0f} % "
                f"of a {motion:.2f} s motion"
            )
            self.log(
                "info",
                "recognizer",
                f"episode {ep} ended at rest: motion ~{motion:.2f} s, decision "
                f"{d.behaviour} on {d.object} at {d.latency:.2f} s = {d.percent:.0f} % "
                f"of the motion",
            )
        else:
            d.status = "unknown"
            r.last_episode = f"episode {ep}: {d.behaviour}/{d.object} at {d.latency:.2f} s ({reason}: % unknown)"
            self.log("info", "recognizer", f"episode {ep} ended ({reason}); % of motion unknown")

    def on_decision(self, msg) -> None:
        """A ``dmp_recognition/Decision`` (``~decision``, one per episode)."""
        with self._lock:
            d = DecisionView(
                episode=int(msg.episode),
                behaviour=msg.behaviour,
                object=msg.object,
                ratio=float(msg.ratio),
                threshold=float(msg.threshold),
                latency=float(msg.latency),
                frames=int(msg.frames),
                mode=msg.mode,
                wall=self.wall(),
            )
            self.recognition.decision = d
            if math.isfinite(d.threshold):
                self.recognition.threshold = d.threshold
            self.log(
                "ok",
                "recognizer",
                f"DECISION episode {d.episode}: {d.behaviour} on {d.object} "
                f"{d.latency:.3f} s after onset (ratio {d.ratio:.2f}, Upsilon "
                f"{d.threshold:g}, {d.frames} frames)",
            )
            self._touch("recognition")

    def expect_episode_reset(self) -> None:
        """The console asked the recognizer to reset: the running episode ends by reset, not rest."""
        with self._lock:
            if self._active_episode is not None:
                self._reset_requested = True

    def set_threshold_shown(self, value: float) -> None:
        """Upsilon confirmed by ``~set_threshold``."""
        with self._lock:
            self.recognition.threshold = float(value)
            self._touch("recognition")

    def set_model_shown(self, path: str, behaviours: list) -> None:
        """Model confirmed by ``~load_model``; its behaviours become label choices."""
        with self._lock:
            self.recognition.model = path
            self.recognition.behaviours = list(behaviours)
            self._model_behaviours = list(behaviours)
            self._refresh_choices()
            self._touch("recognition")
