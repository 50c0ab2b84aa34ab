"""dynamic_reconfigure of the recognizer node (``cfg/Recognizer.cfg``; rqt_reconfigure, ``dynparam``).

What can change while the node runs, and when it applies (as the ``~set_threshold`` service, which stays as a
thin alias for the threshold):

- ``upsilon`` / ``never_decide`` (Upsilon = inf): through :meth:`RecognizerPipeline.set_threshold`, at once when
  no episode runs, else when the current episode ends;
- the segmentation thresholds (``speed_threshold`` m/s, ``confirm_frames``, ``rest_duration`` s,
  ``velocity_window`` frames, ``max_episode_duration`` s, ``track_loss_reset`` s, 0 = off) and ``mode_params`` (a
  YAML mapping merged over the mode's parameters): at the first frame boundary with no episode running. A new
  ``velocity_window`` starts a fresh motion history. ``mode_params`` is checked by building the recognizer
  first; a rejected value is logged and the previous one shown again.

The server lives in the node's ``~reconfigure`` namespace (``rosrun dynamic_reconfigure dynparam set
/recognizer/reconfigure speed_threshold 0.08``), so its parameters never mix with the node's validated private
parameters; at start-up it is seeded with the node's values, not the .cfg defaults. :meth:`Reconfigurer.handle`
is plain Python (tested without ROS); :func:`attach` adds the server.
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace
from typing import Any

NAMESPACE = "reconfigure"
UPSILON_MAX = 1000.0  # cfg range of upsilon; larger values are shown as never_decide
SEGMENTATION_KEYS = (
    "speed_threshold",
    "confirm_frames",
    "rest_duration",
    "velocity_window",
    "max_episode_duration",
    "track_loss_reset",
)


class ReconfigureError(ValueError):
    """A reconfiguration request that cannot be applied (the message says why)."""


def parse_mode_params(text: str, mode: str) -> dict:
    """The mapping of a ``mode_params`` string (YAML; "" = no change). Raises :class:`ReconfigureError`."""
    import yaml

    if not text.strip():
        return {}
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ReconfigureError(f"mode_params is not YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(value, dict):
        raise ReconfigureError(f"mode_params must be a YAML mapping, got {text!r}")
    if "threshold" in value:
        raise ReconfigureError("mode_params/threshold: set the threshold with upsilon")
    if mode == "paper" and value:
        raise ReconfigureError("mode 'paper' takes no mode_params (its only parameter is upsilon)")
    return {str(k): v for k, v in value.items()}


class Reconfigurer:
    """Applies dynamic_reconfigure requests to a :class:`~.recognizer_pipeline.RecognizerPipeline`.

    Parameters
    ----------
    pipeline : RecognizerPipeline
    log : callable, optional
        ``log(text)`` for accepted and rejected changes (the node passes ``rospy.loginfo``).
    """

    def __init__(self, pipeline, log=print) -> None:
        self.pipeline = pipeline
        self.log = log
        self._pending: dict = {}
        self._lock = threading.Lock()
        self._mode_params_text = ""
        self.server: Any = None  # the dynamic_reconfigure Server (untyped library), set by attach()
        self.shown = self.current()  # the configuration the server shows (what the last request was answered with)

    # ------------------------------------------------------------------ current values
    def current(self) -> dict:
        """The values in force, in the .cfg's names and units."""
        p = self.pipeline.params
        s = p.segmentation
        thr = self._target_threshold()
        shown = thr if math.isfinite(thr) else (p.upsilon if math.isfinite(p.upsilon) else UPSILON_MAX)
        return {
            "upsilon": min(shown, UPSILON_MAX),
            "never_decide": not math.isfinite(thr),
            "mode_params": self._mode_params_text,
            "speed_threshold": s.speed_threshold,
            "confirm_frames": s.confirm_frames,
            "rest_duration": s.rest_duration,
            "velocity_window": s.velocity_window,
            "max_episode_duration": s.max_episode_duration,
            "track_loss_reset": 0.0 if s.track_loss_reset is None else s.track_loss_reset,
        }

    def _target_threshold(self) -> float:
        pending = getattr(self.pipeline, "_pending", None)
        return float(pending[1]) if pending is not None else float(self.pipeline.threshold)

    # ------------------------------------------------------------------ requests
    def handle(self, config: dict, level: int = 0) -> dict:
        """Apply a request (``config``: every .cfg parameter); returns the configuration to show, with rejected
        values replaced by the ones in force."""
        cur = self.current()
        out = dict(config)
        # threshold: only when the request changes it (a value set meanwhile through ~set_threshold stays);
        # the pipeline defers it to the end of a running episode itself
        thr = math.inf if config.get("never_decide") else float(config.get("upsilon", cur["upsilon"]))
        asked = (config.get("upsilon"), bool(config.get("never_decide")))
        if (
            asked != (self.shown.get("upsilon"), bool(self.shown.get("never_decide")))
            and thr != self._target_threshold()
        ):
            try:
                applied = self.pipeline.set_threshold(thr)
                self.log(f"reconfigure: Upsilon {thr:g} ({'now' if applied else 'when the episode ends'})")
            except ValueError as exc:
                self.log(f"reconfigure: Upsilon {thr:g} rejected: {exc}")
                out["upsilon"], out["never_decide"] = cur["upsilon"], cur["never_decide"]
        changes = {}
        for key in SEGMENTATION_KEYS:
            if key in config and config[key] != cur[key]:
                changes[key] = config[key]
        text = str(config.get("mode_params", "") or "")
        if text != self._mode_params_text:
            try:
                extra = parse_mode_params(text, self.pipeline.params.mode)
                merged = {**self.pipeline.params.mode_params, **extra}
                self._check_mode_params(merged)
                changes["mode_params"] = merged
                self._mode_params_text = text
            except (ReconfigureError, ValueError) as exc:
                self.log(f"reconfigure: mode_params {text!r} rejected: {exc}")
                out["mode_params"] = self._mode_params_text
        if changes:
            with self._lock:
                self._pending.update(changes)
            if not self.apply_pending():
                self.log(f"reconfigure: {', '.join(sorted(changes))} apply when the episode ends")
        self.shown = dict(out)
        return out

    def _check_mode_params(self, mode_params: dict) -> None:
        p, pipe = self.pipeline.params, self.pipeline
        pipe.factory(
            p.mode,
            pipe.library,
            threshold=pipe.threshold,
            rate_hz=p.rollout_rate_hz,
            rollout_horizon=p.rollout_horizon,
            mode_params=mode_params,
        )

    @property
    def pending(self) -> dict:
        """Changes waiting for the end of the running episode."""
        with self._lock:
            return dict(self._pending)

    def apply_pending(self) -> bool:
        """Apply waiting changes if no episode runs (call after every frame); True when nothing is left waiting."""
        from dmp_recognition.recognition.episodes import IDLE, MotionSegmenter

        with self._lock:
            if not self._pending:
                return True
            pipe = self.pipeline
            with pipe._lock:
                if pipe.runner.phase != IDLE:
                    return False
                changes, self._pending = self._pending, {}
                p = pipe.params
                seg = {k: v for k, v in changes.items() if k in SEGMENTATION_KEYS}
                if "track_loss_reset" in seg:
                    seg["track_loss_reset"] = None if seg["track_loss_reset"] <= 0 else float(seg["track_loss_reset"])
                s = p.segmentation = replace(p.segmentation, **seg)
                runner = pipe.runner
                if "velocity_window" in seg:  # new estimators: a fresh motion history
                    runner.segmenter = MotionSegmenter(
                        speed_threshold=s.speed_threshold,
                        confirm_frames=s.confirm_frames,
                        rest_duration=s.rest_duration,
                        velocity_window=s.velocity_window,
                    )
                else:
                    runner.segmenter.speed_threshold = float(s.speed_threshold)
                    runner.segmenter.confirm_frames = int(s.confirm_frames)
                    runner.segmenter.rest_duration = float(s.rest_duration)
                runner.max_episode_duration = float(s.max_episode_duration)
                if "mode_params" in changes:
                    p.mode_params = changes["mode_params"]
                    runner.recognizer = pipe._build(pipe.library, pipe.threshold)
            self.log(f"reconfigure: applied {', '.join(f'{k}={v}' for k, v in sorted(changes.items()))}")
            return True


def attach(pipeline, log=None) -> Reconfigurer:
    """The :class:`Reconfigurer` of ``pipeline`` with a dynamic_reconfigure server in ``~reconfigure``
    (rospy initialised); without dynamic_reconfigure or the generated config the server is left out (warning)."""
    import rospy

    rec = Reconfigurer(pipeline, log or rospy.loginfo)
    try:
        from dynamic_reconfigure.server import Server

        from dmp_recognition.cfg import RecognizerConfig
    except ImportError as exc:
        rospy.logwarn(f"recognizer: no dynamic_reconfigure ({exc}); use ~set_threshold")
        rec.server = None
        return rec
    ns = rospy.resolve_name("~" + NAMESPACE)
    for key, value in rec.current().items():  # seed: the server starts from the node's values
        rospy.set_param(f"{ns}/{key}", value)
    started: list[bool] = []

    def callback(config, level):
        if not started:  # the server's first call echoes the seeded values
            started.append(True)
            rec.shown = {k: config[k] for k in rec.current() if k in config}
            return config
        shown = rec.handle(dict(config), level)
        for k, v in shown.items():
            if k in config:
                config[k] = v
        return config

    rec.server = Server(RecognizerConfig, callback, namespace=ns)
    return rec
