"""rospy recognizer node (thin): LCM marker frames -> :class:`~.recognizer_pipeline.RecognizerPipeline` -> ROS.

Threads: the LCM receive thread (:class:`~.bridge_lcm.LcmReceiver`) only queues raw messages; the recognizer
thread decodes, runs the episode logic and publishes; rospy's threads serve the services (each waits at most
for the frame in progress); a timer publishes the rviz markers and another the diagnostics.

Topics (private, remap as needed): ``~signals`` (dmp_recognition/RecognitionSignals, every processed frame),
``~decision`` (dmp_recognition/Decision, once per episode), ``~marker_frames`` (dmp_recognition/MarkerFrame,
every decoded LCM frame), ``~visualization`` (visualization_msgs/MarkerArray), ``/tf`` (wrist and objects) and
``/diagnostics``. Services: ``~reset`` (std_srvs/Trigger), ``~set_threshold`` (dmp_recognition/SetThreshold),
``~load_model`` (dmp_recognition/LoadModel). Parameters: ``config/recognizer.yaml``
(:mod:`dmp_recognition.ros.params`).
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

import rospy
import tf2_ros
from diagnostic_updater import Updater
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import MarkerArray

from dmp_recognition import schema
from dmp_recognition.mocap.errors import LcmOpenError
from dmp_recognition.msg import Decision as DecisionMsg
from dmp_recognition.msg import MarkerFrame as MarkerFrameMsg
from dmp_recognition.msg import RecognitionSignals
from dmp_recognition.recognition import OnlineRecognizer, RecognizerInputError
from dmp_recognition.ros import recognizer_diagnostics as diag
from dmp_recognition.ros import recognizer_messages as rm
from dmp_recognition.ros.bridge_lcm import FrameQueue
from dmp_recognition.ros.marker_input import open_input
from dmp_recognition.ros.params import (
    ParameterError,
    RecognizerParams,
    check_model_folder,
    effective_tree,
    load_params,
    resolve_path,
)
from dmp_recognition.ros.recognizer_pipeline import FrameOutput, RecognizerPipeline
from dmp_recognition.ros.recognizer_reconfigure import attach as attach_reconfigure
from dmp_recognition.srv import LoadModel, LoadModelResponse, SetThreshold, SetThresholdResponse

DEFAULT_NODE_NAME = "recognizer"
QUEUE_WAIT_S = 0.1  # longest wait of the recognizer thread on an empty queue (bounds the stop latency)
DIAGNOSTICS_TICK_S = 0.1  # how often the updater checks whether ~diagnostic_period has passed
EXIT_STARTUP = 2
# Python's default 5 ms GIL switch interval would let the recognizer thread delay rospy's writer threads by up
# to 5 ms; 0.5 ms keeps the hand-over below the latency goal (1-2 ms) at a negligible cost.
GIL_SWITCH_INTERVAL_S = 0.0005
VIZ_QUEUE_SIZE = 2  # rviz markers: only the newest matter
WORKER_JOIN_S = 1.0  # longest wait for the recognizer thread at shutdown
LOG_THROTTLE_S = 5.0  # at most one error log line per this many seconds for repeated failures


class UnknownModeError(ParameterError):
    """The ``mode`` parameter names no recognizer mode."""


class StartupError(RuntimeError):
    """The node cannot start (model, LCM); the message says why and what to do."""


def make_recognizer(
    mode: str,
    library,
    *,
    threshold: float = 1.9,
    rate_hz: float = 30.0,
    rollout_horizon: float = 0.2,
    mode_params: dict | None = None,
) -> OnlineRecognizer:
    """The recognizer of ``mode`` from the node's parameters, built by the one factory
    (:func:`dmp_recognition.recognition.factory.make_recognizer`).

    Parameters
    ----------
    mode : str
        ``~mode``: ``"paper"`` or another mode of :mod:`dmp_recognition.recognition.modes`.
    library : BehaviourLibrary
        Fitted behaviour library.
    threshold : float, optional (default: 1.9)
        ``~upsilon`` (>= 1; inf never decides).
    rate_hz : float, optional (default: 30)
        ``~rollout_rate_hz``: the rate of the marker stream, Hz; every mode runs at it.
    rollout_horizon : float, optional (default: 0.2)
        ``~rollout_horizon``, s. Paper mode: seconds simulated at onset. The other modes: the prediction horizon
        in seconds when it is not the default 1.0 (then ``~mode_params`` must not also give ``horizon``);
        at the default the mode's own ``horizon`` (frames) applies.
    mode_params : dict, optional
        ``~mode_params``: parameters of the mode.

    Raises
    ------
    UnknownModeError
        For a mode the factory does not know, or parameters it rejects (the message names them).
    """
    from dmp_recognition.recognition import modes

    params = dict(mode_params or {})
    if "rate_hz" in params:
        raise UnknownModeError(f"~mode_params has rate_hz {params['rate_hz']!r}: the stream's rate is ~rollout_rate_hz")
    default_horizon = RecognizerParams.__dataclass_fields__["rollout_horizon"].default
    # the default ~rollout_horizon leaves a re-anchored mode's own horizon (frames) in place
    horizon = None if mode != "paper" and rollout_horizon == default_horizon else rollout_horizon
    if mode not in modes.MODES:
        raise UnknownModeError(f"~mode {mode!r} is not a recognizer mode; available: {', '.join(modes.mode_names())}")
    try:
        return modes.make_recognizer(
            library, mode, threshold=threshold, rate_hz=rate_hz, rollout_horizon=horizon, **params
        )
    except (modes.ModeError, OSError, ValueError) as exc:
        raise UnknownModeError(
            f"~mode {mode!r} with ~mode_params {params}, ~rollout_rate_hz {rate_hz}, "
            f"~rollout_horizon {rollout_horizon}: {exc}"
        ) from exc


def load_library(path):
    """Load and check a behaviour library for the node (3-D, fitted).

    Raises
    ------
    StartupError
        The folder is missing, not a model, corrupt (``ModelFormatError`` message) or not 3-D.
    """
    from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError

    folder = resolve_path(str(path))
    try:
        lib = BehaviourLibrary.load(folder)
    except (ModelFormatError, OSError) as exc:
        raise StartupError(f"cannot load the model {folder}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - a model file must never crash the node: report it as unusable
        raise StartupError(f"cannot load the model {folder}: {type(exc).__name__}: {exc}") from exc
    if lib.dim_ != 3:
        raise StartupError(f"model {folder} is {lib.dim_}-D; the marker frames are 3-D (train on 3-D trials)")
    return lib


def load_model_request(pipeline: RecognizerPipeline, model_path: str) -> tuple[bool, bool, str, list]:
    """What ``~load_model`` does: load and check the model at ``model_path`` and hand it to the pipeline.

    A behaviour library folder replaces the library (mode, Upsilon and mode parameters stay). A deployed model
    folder (``deployment.json``) brings its whole configuration — library, mode, Upsilon, mode parameters and
    model files — unless the node runs paper mode, which then takes the folder's regression-trained library, or
    mode ``fused_reject``, which takes the folder's during-motion reject configuration.

    Returns ``(success, applied now, message, behaviours)``. On any failure (missing, corrupt or out-of-range model,
    wrong dimension, a recognizer that cannot be built on it) the message says why and the pipeline keeps its model.
    """
    try:
        from dmp_recognition.recognition import deployment as dp

        folder = resolve_path(model_path)
        what = ""
        if dp.is_deployment(folder) and pipeline.params.mode == "paper":
            folder = dp.Deployment.load(folder).library_folder("paper")
            lib = load_library(folder)
            applied = pipeline.set_library(lib, str(folder))
        elif dp.is_deployment(folder):
            dep = dp.Deployment.load(folder)
            conf = dep.node_parameters("reject" if dep.which(pipeline.params.mode) == "reject" else "deployed")
            lib = load_library(conf["model_path"])
            applied = pipeline.set_configuration(
                lib, conf["model_path"], conf["mode"], conf["upsilon"], conf["mode_params"]
            )
            what = f" (its deployed configuration: mode {conf['mode']}, Upsilon {conf['upsilon']:g})"
        else:
            lib = load_library(folder)
            applied = pipeline.set_library(lib, str(folder))
    except (StartupError, RecognizerInputError, ParameterError, ValueError) as exc:
        return False, False, str(exc), []
    except Exception as exc:  # noqa: BLE001 - the service answers every request; the node keeps its model
        return False, False, f"cannot use the model {model_path}: {type(exc).__name__}: {exc}", []
    when = "now" if applied else "when the current episode ends"
    return True, applied, f"model {model_path}{what} applies {when}", list(lib.behaviours_)


def build_pipeline(params: RecognizerParams) -> RecognizerPipeline:
    """Model + recognizer + episode logic from validated parameters (every start-up check except LCM)."""
    try:
        folder = check_model_folder(params)
    except ParameterError as exc:
        raise StartupError(str(exc)) from exc
    library = load_library(folder)
    make_recognizer(
        params.mode,
        library,
        threshold=params.upsilon,
        rate_hz=params.rollout_rate_hz,
        rollout_horizon=params.rollout_horizon,
        mode_params=params.mode_params,
    )
    return RecognizerPipeline(params, library, make_recognizer)


class RecognizerNode:
    """Wires LCM input, the pipeline, publishers, services, rviz markers and diagnostics.

    Parameters
    ----------
    params : RecognizerParams
    pipeline : RecognizerPipeline
    """

    def __init__(self, params: RecognizerParams, pipeline: RecognizerPipeline) -> None:
        self.params = params
        self.pipeline = pipeline
        self.monitor = diag.Monitor(params)
        op = params.output
        self.pub_signals = rospy.Publisher("~signals", RecognitionSignals, queue_size=op.queue_size)
        self.pub_decision = rospy.Publisher("~decision", DecisionMsg, queue_size=op.queue_size)
        self.pub_frames = (
            rospy.Publisher("~marker_frames", MarkerFrameMsg, queue_size=op.queue_size) if op.marker_frames else None
        )
        self.pub_viz = (
            rospy.Publisher("~visualization", MarkerArray, queue_size=VIZ_QUEUE_SIZE) if op.visualization else None
        )
        self.tf = tf2_ros.TransformBroadcaster() if op.tf else None
        self._last_out: FrameOutput | None = None
        self._viz_dirty = False
        self._stop = threading.Event()
        channels = [params.input.channel] + ([params.input.status_channel] if params.input.status_channel else [])
        self.queue = FrameQueue(params.input.queue_size)
        self.receiver = open_input(params, channels, self.queue)
        self.services = [
            rospy.Service("~reset", Trigger, self._on_reset),
            rospy.Service("~set_threshold", SetThreshold, self._on_set_threshold),
            rospy.Service("~load_model", LoadModel, self._on_load_model),
        ]
        self.reconfigure = attach_reconfigure(pipeline)
        self.updater = Updater()
        self.updater.setHardwareID(params.diagnostics.hardware_id)
        self._diag_cache: tuple | None = None
        self.updater.add("input", self._diag_input)
        self.updater.add("latency", self._diag_latency)
        self.updater.add("markers", self._diag_markers)
        self.updater.add("episodes", self._diag_episodes)
        if params.input.status_channel:
            self.updater.add("driver", lambda stat: diag.fill_driver(stat, self.monitor))
        self._worker = threading.Thread(target=self._work, name="recognizer", daemon=True)
        self._timers = [rospy.Timer(rospy.Duration(DIAGNOSTICS_TICK_S), lambda _e: self.updater.update())]
        if self.pub_viz is not None:
            self._timers.append(rospy.Timer(rospy.Duration(1.0 / op.visualization_rate_hz), self._publish_viz))

    # ------------------------------------------------------------------ run
    def start(self) -> RecognizerNode:
        """Start the input (LCM or ROS topic) receive and recognizer threads."""
        self._worker.start()
        self.receiver.start()
        rospy.loginfo(
            f"recognizer: mode {self.params.mode}, Upsilon {self.pipeline.threshold:g}, model "
            f"{self.pipeline.model_path} ({', '.join(self.pipeline.library.behaviours_)}), objects "
            f"{self.params.objects}, wrist {self.params.wrist_marker!r}; input {self.input_description()}"
        )
        return self

    def input_description(self) -> str:
        """Where the marker frames come from, for the start-up log: the LCM URL and channel, or the ROS topic."""
        inp = self.params.input
        if inp.source == "ros":
            return f"ROS topic {rospy.resolve_name(inp.topic)}"
        return f"LCM {inp.lcm_url or '(default URL)'} channel {inp.channel}"

    def shutdown(self) -> None:
        """Stop the threads and timers."""
        self._stop.set()
        for t in self._timers:
            t.shutdown()
        self.receiver.stop()
        if self._worker.is_alive():
            self._worker.join(timeout=WORKER_JOIN_S)

    def _work(self) -> None:
        status_channel = self.params.input.status_channel
        while not self._stop.is_set():
            item = self.queue.get(QUEUE_WAIT_S)
            if item is None:
                continue
            if status_channel and item.channel == status_channel:
                self._on_status(item)
                continue
            try:
                out = self.pipeline.process(item.data, item.wall)
                self.reconfigure.apply_pending()
                self._publish(out)
            except Exception as exc:  # noqa: BLE001 - the node keeps running; the error is logged and counted
                self.pipeline.note_error(f"frame failed: {type(exc).__name__}: {exc}")
                rospy.logerr_throttle(LOG_THROTTLE_S, f"recognizer: frame failed: {type(exc).__name__}: {exc}")
                continue
            if out.frame is not None:
                lat = item.wall - out.frame.utime * 1e-6 if out.frame.utime > 0 else math.nan
                self.monitor.record(item.mono, time.monotonic(), out.wrist is not None, lat)

    def _on_status(self, item) -> None:
        from dmp_recognition_lcm import driver_status_t

        try:
            self.monitor.record_driver_status(driver_status_t.decode(item.data), item.mono)
        except ValueError:
            self.monitor.status_errors += 1

    def _publish(self, out: FrameOutput) -> None:
        if out.frame is None:
            return
        mode = self.params.mode
        if out.processed:
            if out.decision is not None:
                self.pub_decision.publish(rm.decision_msg(out, mode))
            self.pub_signals.publish(rm.signals_msg(out, mode))
        if self.pub_frames is not None:
            self.pub_frames.publish(rm.marker_frame_msg(out))
        if out.processed and self.tf is not None:
            tfs = rm.transforms(out, self.params)
            if tfs:
                self.tf.sendTransform(tfs)
        if out.processed:
            self._last_out = out
            self._viz_dirty = True
        if out.decision is not None:
            d = out.decision
            rospy.loginfo(
                f"recognizer: episode {out.episode}: {d.behaviour} on {d.object} (ratio {d.ratio:.3g}, "
                f"{d.elapsed * 1e3:.0f} ms after onset, {d.frame + 1} frames)"
            )
        if out.ended_rejected and out.final_state is not None:
            st = out.final_state
            why = st.reject_reason or "reject option"
            if st.reject_reason == "rest":
                why += f", rest misfit {100 * st.rest_misfit:.1f} cm"
            retracted = (
                ""
                if st.decision is None
                else (f"; its decision {st.decision.behaviour} on {st.decision.object} is retracted")
            )
            rospy.logwarn(f"recognizer: episode {out.episode} ended rejected: no known action ({why}){retracted}")

    def _publish_viz(self, _event=None) -> None:
        out = self._last_out
        if out is None or not self._viz_dirty or self.pub_viz is None:
            return
        self._viz_dirty = False
        observed = self.pipeline.observed()
        paths = self.pipeline.simulated_paths(self.params.output.lookahead)
        self.pub_viz.publish(rm.visualization_msg(out, self.params, observed, paths))

    # ------------------------------------------------------------------ services
    def _on_reset(self, _req) -> TriggerResponse:
        msg = self.pipeline.reset()
        rospy.loginfo(f"recognizer: reset: {msg}")
        return TriggerResponse(success=True, message=msg)

    def _on_set_threshold(self, req) -> SetThresholdResponse:
        try:
            applied = self.pipeline.set_threshold(req.threshold)
        except RecognizerInputError as exc:
            return SetThresholdResponse(success=False, applied=False, message=str(exc))
        when = "now" if applied else "when the current episode ends"
        rospy.loginfo(f"recognizer: Upsilon {req.threshold:g} ({when})")
        return SetThresholdResponse(success=True, applied=applied, message=f"Upsilon {req.threshold:g} applies {when}")

    def _on_load_model(self, req) -> LoadModelResponse:
        ok, applied, message, behaviours = load_model_request(self.pipeline, req.model_path)
        if ok:
            rospy.loginfo(f"recognizer: {message}")
        else:
            rospy.logwarn(f"recognizer: load_model refused, keeping {self.pipeline.model_path}: {message}")
        return LoadModelResponse(success=ok, applied=applied, message=message, behaviours=behaviours)

    # ------------------------------------------------------------------ diagnostics
    def _diag_context(self) -> tuple:
        now = time.monotonic()
        if self._diag_cache is None or now - self._diag_cache[0] > DIAGNOSTICS_TICK_S:
            snap = self.pipeline.snapshot()
            qi = {
                "depth": len(self.queue),
                "high_water": self.queue.high_water,
                "overflows": self.queue.overflows,
                "receiver_alive": self.receiver.alive or self._stop.is_set(),
                "receiver_error": self.receiver.error,
            }
            deltas = self.monitor.deltas(
                snap["counters"], {"queue_overflows": self.queue.overflows, "late": self.monitor.late}
            )
            self._diag_cache = (now, snap, qi, deltas)
        return self._diag_cache[1:]

    def _diag_input(self, stat):
        snap, qi, deltas = self._diag_context()
        return diag.fill_input(stat, snap, self.monitor, qi, deltas)

    def _diag_latency(self, stat):
        _snap, qi, deltas = self._diag_context()
        return diag.fill_latency(stat, self.monitor, qi, deltas)

    def _diag_markers(self, stat):
        snap, _qi, deltas = self._diag_context()
        return diag.fill_markers(stat, snap, self.monitor, deltas)

    def _diag_episodes(self, stat):
        snap, _qi, deltas = self._diag_context()
        return diag.fill_episodes(stat, snap, deltas)


def build_parser() -> argparse.ArgumentParser:
    """Command line of ``scripts/recognizer_node`` (ROS remappings and ``_param:=value`` pass through)."""
    return argparse.ArgumentParser(
        prog="recognizer_node",
        description="Online action recognizer (Akgun, Tunaoglu & Sahin 2010) as a ROS node: subscribes to the "
        "VZ4000 driver's LCM marker frames, runs the episode logic and the recognizer and publishes "
        "~signals, ~decision, ~marker_frames, ~visualization, /tf and /diagnostics; services ~reset, "
        "~set_threshold, ~load_model. Parameters (private namespace) are documented in "
        "config/recognizer.yaml; ~model_path is required. Start it with roslaunch "
        "(launch/recognition.launch, demo.launch, replay.launch).",
    )


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/recognizer_node``; returns the exit code (2: start-up error)."""
    argv = list(sys.argv if argv is None else argv)
    build_parser().parse_args(rospy.myargv(argv)[1:])
    rospy.init_node(DEFAULT_NODE_NAME, argv=argv)
    try:
        raw = rospy.get_param("~", {})
        params = load_params(raw)
        # the parameters in force, defaults included, for the tools that read them from the master
        rospy.set_param("~", schema.merge(raw or {}, effective_tree(params)))
        pipeline = build_pipeline(params)
        node = RecognizerNode(params, pipeline)
    except (ParameterError, StartupError, RecognizerInputError, LcmOpenError) as exc:
        text = f"recognizer: start-up error: {exc}"
        rospy.logfatal(text)
        print(text, file=sys.stderr, flush=True)
        return EXIT_STARTUP
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    rospy.on_shutdown(node.shutdown)
    node.start()
    rospy.spin()
    return 0
