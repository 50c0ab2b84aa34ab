"""Parameters of the recognizer node: the private ROS parameter tree (``config/recognizer.yaml``) ->
:class:`RecognizerParams`, validated at start-up by the package's schema layer (:mod:`dmp_recognition.schema`).

No rospy here: :func:`load_params` takes the mapping ``rospy.get_param("~")`` returns, so the validation is
tested without a ROS master. The defaults live once, in the section dataclasses below (``config/recognizer.yaml``
documents them with comments); every key has a type and a range, unknown keys are errors (a typo must not
silently fall back to a default), and every error is one line naming the parameter as it is set
(``~segmentation/speed_threshold: ...``). Units: metres, seconds, Hz, m/s, m/s^2.

Stale parameters: the launch files start the node with ``clear_params="true"``, so roslaunch deletes the node's
private namespace before it loads this launch's parameters, and every key the node sees was set by this launch;
an unknown key is then always a typo of this launch and an error. A node started by hand (``rosrun``) on a master
that still holds a mistyped key from an earlier run gets the same one-line error, which says how to delete it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, StringConstraints

from dmp_recognition import paths, schema
from dmp_recognition.preprocessing import DEFAULT_SPEED_THRESHOLD, VELOCITY_WINDOW_FRAMES
from dmp_recognition.recognition import episodes as ep

TIME_SOURCES = ("auto", "device", "host")
STAMP_SOURCES = ("host", "receive")
DEFAULT_FRAMES_CHANNEL = "VZ4000_FRAMES"  # config/vz4000.yaml lcm.frames_channel
DEFAULT_STATUS_CHANNEL = "VZ4000_STATUS"  # config/vz4000.yaml lcm.status_channel
#: longest episode / rollout the node accepts, s (also the rollout policy's hard bound)
MAX_EPISODE_S = 60.0
#: highest rate of a timer of the node (rviz markers), Hz: rospy timers at higher rates only burn the CPU
MAX_TIMER_HZ = 100.0
HOUR_S = 3600.0
AUTO_MIN_FRAME_INTERVAL_S = 0.005  # the automatic gates.min_frame_interval's ceiling, s (see GateParams)

Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, pattern=r"^\S+$")]
Text = Annotated[str, StringConstraints(strip_whitespace=True)]
NonEmpty = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1)]
Seconds = Annotated[float, Field(gt=0, le=HOUR_S)]
Fraction = Annotated[float, Field(ge=0, le=1)]
Point3 = tuple[float, float, float]
#: keys of the private namespace that belong to libraries the node uses, not to this schema
FOREIGN_KEYS = ("reconfigure",)  # dynamic_reconfigure's ~reconfigure/ (the server's own parameters)


class ParameterError(schema.ConfigError):
    """A recognizer node parameter is missing, unknown, of the wrong type or out of range (one line, names it).

    ``ParameterError(key, reason)`` prints ``key: reason``; ``ParameterError(message)`` prints the message.
    """

    def __init__(self, key: str, reason: str | None = None) -> None:
        if reason is None:
            key, reason = "", key
        super().__init__(key, reason)


def package_root() -> Path:
    """The package's share folder (source tree, devel or install space)."""
    return paths.package_root()


@schema.section
@dataclass
class SegmentationParams:
    """Episode logic (:class:`~dmp_recognition.recognition.episodes.MotionSegmenter` and ``EpisodeRunner``).

    Attributes
    ----------
    speed_threshold : float (default: 0.05)
        Wrist speed (m/s) above which motion starts / below which it rests (the paper's threshold).
    confirm_frames : int (default: 3)
        Consecutive frames above the threshold needed for an onset.
    rest_duration : float (default: 0.3)
        Seconds below the threshold that end an episode.
    velocity_window : int (default: 5)
        Frames of the causal velocity fit.
    max_episode_duration : float (default: 5.0)
        Seconds after which an episode ends without a rest (at most 60 s: the rollouts' bound).
    track_loss_reset : float or None (default: 0.15)
        While idle, a wrist that reappears after being invisible for more than this many seconds starts a fresh
        motion history (the velocity estimate would otherwise span the jump, e.g. the actor returning to the
        start pose out of view, and fake an onset). None disables the rule.
    """

    speed_threshold: Annotated[float, Field(gt=0, le=10)] = DEFAULT_SPEED_THRESHOLD
    confirm_frames: Annotated[int, Field(ge=1, le=100)] = ep.CONFIRM_FRAMES
    rest_duration: Annotated[float, Field(ge=0, le=MAX_EPISODE_S)] = ep.REST_DURATION_S
    velocity_window: Annotated[int, Field(ge=2, le=1000)] = VELOCITY_WINDOW_FRAMES
    max_episode_duration: Annotated[float, Field(gt=0, le=MAX_EPISODE_S)] = ep.MAX_EPISODE_DURATION_S
    track_loss_reset: Seconds | None = 0.15


@schema.section
@dataclass
class InputParams:
    """LCM input.

    Attributes
    ----------
    lcm_url : str (default: "")
        LCM URL; "" = LCM's default (``$LCM_DEFAULT_URL`` or udpm://239.255.76.67:7667).
    source : {"lcm", "ros"} (default: "lcm")
        Where the marker frames come from: the driver's LCM channel, or ``dmp_recognition/MarkerFrame`` on the
        ROS topic ``topic`` (``rosbag play`` of a recorded ``~marker_frames``; :mod:`.marker_input`).
    topic : str (default: "marker_frames")
        ROS input topic, relative to the node's namespace (set it with ``<remap from="marker_frames" .../>``).
    channel : str (default: "VZ4000_FRAMES")
        Channel of the driver's ``marker_frame_t``.
    status_channel : str (default: "VZ4000_STATUS")
        Channel of the driver's ``driver_status_t`` (shown in diagnostics); "" = not subscribed.
    time_source : {"auto", "device", "host"} (default: "auto")
        Time base of the episode logic: the device time of the frame, the driver's host receive time
        (``utime``), or the device time when finite and else the host time.
    time_reset_threshold : float (default: 1.0)
        A frame older than the previous one by more than this (s) is a restarted stream (a replayed log, a
        device time reset): the episode logic restarts. Smaller backward steps are out-of-order frames (dropped).
    max_frame_gap : float or None (default: 1.0)
        A frame newer than the previous one by more than this (s) is a jump forward in time (a stalled or
        restarted stream, a corrupt time stamp): an episode in progress ends there (counted ``time_jumps``) and
        the motion history restarts. None: only the episode limit (``segmentation.max_episode_duration``) applies.
    object_hold : float (default: 10.0)
        Seconds an occluded object marker keeps its last visible position (.inf: for ever).
    queue_size : int (default: 1000)
        Frames buffered between the LCM thread and the recognizer thread; when full the oldest is dropped.
    expected_rate_hz : float (default: 30.0)
        Input rate the diagnostics expect.
    """

    lcm_url: Text = ""
    source: Literal["lcm", "ros"] = "lcm"
    topic: Name = "marker_frames"
    channel: NonEmpty = DEFAULT_FRAMES_CHANNEL
    status_channel: Text = DEFAULT_STATUS_CHANNEL
    time_source: Literal["auto", "device", "host"] = "auto"
    time_reset_threshold: Seconds = 1.0
    max_frame_gap: Seconds | None = 1.0
    object_hold: Annotated[float, Field(ge=0, allow_inf_nan=True)] = 10.0
    queue_size: Annotated[int, Field(ge=1, le=1_000_000)] = 1000
    expected_rate_hz: Annotated[float, Field(gt=0, le=10_000)] = 30.0


@schema.section
@dataclass
class GateParams:
    """Plausibility gates of the input, applied before the episode logic. A wrist position that fails one is
    treated as not seen (counted per reason); an object position outside the workspace is never held. So no
    implausible frame starts, extends or decides an episode, and no decision carries a position outside the
    workspace.

    Attributes
    ----------
    workspace_min, workspace_max : (x, y, z) (default: (-1, -1.5, 0) and (2, 1.5, 2.5))
        Corners of the axis-aligned box (metres, world frame of the driver's calibration) in which the wrist and
        the objects can be; the default fits the demo's and the shipped data's table set-up with a metre to spare.
    max_speed : float (default: 10.0)
        Highest plausible wrist speed between two accepted frames, m/s (human reaching peaks near 2-4 m/s).
    max_acceleration : float (default: 500.0)
        Highest plausible wrist acceleration over three accepted frames (finite differences, so marker noise
        counts too), m/s^2.
    min_frame_interval : float or None (default: None = auto)
        Frames closer in time than this to the previous frame (s) are implausible and dropped (counted
        ``implausible_interval``): noise stamped at kHz rates would otherwise fake motion. None: half the frame
        period of ``input.expected_rate_hz``, at most 0.005 s (5 ms up to 100 Hz, 1.7 ms at 300 Hz, 0.5 ms at
        1 kHz), see :meth:`frame_interval_floor`. A value that would drop every frame of the expected stream
        (>= its frame period) is refused. 0 disables the gate.
    reference_timeout : float (default: 0.25)
        Seconds an accepted wrist position stays the reference of the speed and acceleration gates; after a
        longer gap the next position is accepted as a new reference.
    """

    workspace_min: Point3 = (-1.0, -1.5, 0.0)
    workspace_max: Point3 = (2.0, 1.5, 2.5)
    max_speed: Annotated[float, Field(gt=0, le=1000)] = 10.0
    max_acceleration: Annotated[float, Field(gt=0, le=1e6)] = 500.0
    min_frame_interval: Annotated[float, Field(ge=0, le=1)] | None = None
    reference_timeout: Annotated[float, Field(gt=0, le=60)] = 0.25

    def frame_interval_floor(self, expected_rate_hz: float) -> float:
        """The ``min_frame_interval`` in force (s) for a stream expected at ``expected_rate_hz`` (Hz)."""
        if self.min_frame_interval is not None:
            return float(self.min_frame_interval)
        return min(AUTO_MIN_FRAME_INTERVAL_S, 0.5 / float(expected_rate_hz))


@schema.section
@dataclass
class FrameParams:
    """TF frame ids.

    Attributes
    ----------
    world : str (default: "")
        Parent frame of everything; "" = the ``frame_id`` carried by each LCM frame (the driver's calibrated
        world frame), or "world" when that is empty.
    wrist : str (default: "wrist")
        TF child frame of the wrist marker.
    object_prefix : str (default: "object_")
        TF child frame of object ``O`` is ``object_prefix + O``.
    """

    world: Text = ""
    wrist: Name = "wrist"
    object_prefix: Text = "object_"


@schema.section
@dataclass
class OutputParams:
    """What the node publishes.

    Attributes
    ----------
    stamp_source : {"host", "receive"} (default: "host")
        Header stamps: the driver's host receive time of the frame (capture time) or the node's receive time
        (for replayed logs, whose recorded times are in the past).
    tf, marker_frames, visualization : bool (default: True)
        Publish TF frames, the bridged ``~marker_frames``, the rviz ``~visualization`` markers.
    visualization_rate_hz : float (default: 10.0)
        Highest rate of ``~visualization``, Hz (0.01 to 100).
    path_points : int (default: 300)
        Longest observed path drawn (frames).
    lookahead : float (default: 0.5)
        Seconds of each hypothesis' simulated path drawn beyond the current time.
    line_width, object_scale : float (default: 0.005, 0.05)
        rviz line width and object sphere diameter, metres.
    queue_size : int (default: 100)
        rospy publisher queue size.
    """

    stamp_source: Literal["host", "receive"] = "host"
    tf: bool = True
    marker_frames: bool = True
    visualization: bool = True
    visualization_rate_hz: Annotated[float, Field(ge=0.01, le=MAX_TIMER_HZ)] = 10.0
    path_points: Annotated[int, Field(ge=2, le=100_000)] = 300
    lookahead: Annotated[float, Field(ge=0, le=MAX_EPISODE_S)] = 0.5
    line_width: Annotated[float, Field(gt=0, le=1)] = 0.005
    object_scale: Annotated[float, Field(gt=0, le=10)] = 0.05
    queue_size: Annotated[int, Field(ge=1, le=10_000)] = 100


@schema.section
@dataclass
class DiagnosticsParams:
    """Diagnostics (``/diagnostics``, diagnostic_updater; its period is ``~diagnostic_period``, default 1 s).

    Attributes
    ----------
    hardware_id : str (default: "vz4000")
    window : float (default: 5.0)
        Seconds over which rates, latencies and occlusion fractions are measured.
    rate_tolerance : float (default: 0.2)
        Relative deviation of the input rate from ``input.expected_rate_hz`` accepted without a warning.
    stale_timeout : float (default: 1.0)
        Seconds without a frame after which the input is reported stale (error).
    check_input_latency : bool (default: True)
        Measure the input latency (node receive time - driver ``utime``); off for replayed logs.
    late_threshold : float (default: 0.05)
        Frames whose input latency exceeds this (s) count as late.
    latency_warn : float (default: 0.01)
        Warn when the 99th percentile of the processing latency (receive -> published) exceeds this (s).
    occlusion_warn : float (default: 0.2)
        Warn when more than this fraction of the window's frames have no visible wrist.
    """

    hardware_id: NonEmpty = "vz4000"
    window: Seconds = 5.0
    rate_tolerance: Annotated[float, Field(gt=0, le=1)] = 0.2
    stale_timeout: Seconds = 1.0
    check_input_latency: bool = True
    late_threshold: Annotated[float, Field(gt=0, le=60)] = 0.05
    latency_warn: Annotated[float, Field(gt=0, le=60)] = 0.01
    occlusion_warn: Fraction = 0.2


@schema.section
@dataclass
class MarkerParams:
    """Marker names: ``wrist`` and ``objects`` (a list of names, object = marker name, or a mapping
    object name -> marker name)."""

    wrist: Name = "wrist"
    objects: Any = field(default_factory=lambda: ["LO", "RO"])


@schema.section
@dataclass
class _Tree:
    """The whole private parameter tree as set on the master (see ``config/recognizer.yaml``)."""

    model_path: Text = ""
    mode: NonEmpty = "paper"
    upsilon: Annotated[float, Field(ge=1, allow_inf_nan=True)] = 1.9
    rollout_rate_hz: Annotated[float, Field(gt=0, le=1000)] = 30.0
    rollout_horizon: Annotated[float, Field(gt=0, le=MAX_EPISODE_S)] = 0.2
    mode_params: dict[str, Any] = field(default_factory=dict)
    markers: MarkerParams = field(default_factory=MarkerParams)
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    input: InputParams = field(default_factory=InputParams)
    gates: GateParams = field(default_factory=GateParams)
    frames: FrameParams = field(default_factory=FrameParams)
    output: OutputParams = field(default_factory=OutputParams)
    diagnostics: DiagnosticsParams = field(default_factory=DiagnosticsParams)
    # read by diagnostic_updater (a library the node uses), validated here so that 0 is refused at start-up
    diagnostic_period: Annotated[float, Field(ge=0.01, le=HOUR_S)] = 1.0


@dataclass
class RecognizerParams:
    """All parameters of the recognizer node (see ``config/recognizer.yaml``).

    Attributes
    ----------
    model_path : str
        Folder of a trained behaviour library or of a deployed recognizer (``deployment.json``; absolute, or
        relative to the package root). Required.
    mode : str (default: "paper"; a deployed folder's mode when ``~mode`` is not set)
        Recognizer mode (:func:`dmp_recognition.ros.recognizer_node.make_recognizer`).
    upsilon : float (default: 1.9; a deployed folder's threshold when ``~mode`` and ``~upsilon`` are not set)
        Decision threshold of the ratio rule (>= 1; .inf never decides).
    rollout_rate_hz : float (default: 30.0)
        Sampling rate of the simulated behaviours, Hz (paper mode: the mocap rate).
    rollout_horizon : float (default: 0.2)
        Paper mode: seconds simulated at onset and at each extension (at most 60; extended on demand up to the
        episode limit). A latency knob only: results do not depend on it; 0.2 s keeps the frame that starts an
        episode or extends the rollout to 6 steps at 30 Hz (1 s took 13 ms on a 2.0 GHz core).
    mode_params : dict (default: {})
        Parameters of a mode other than ``paper`` (:mod:`dmp_recognition.recognition.modes`), e.g.
        ``{horizon: 3, leads: all}`` for ``reanchored``; relative ``calibration``, ``onset_prior`` and
        ``rest_check`` paths are taken from the package root. The threshold is always ``upsilon``.
    wrist_marker : str (default: "wrist")
        Marker name of the wrist (the recognised end-effector).
    objects : dict of str to str (default: {"LO": "LO", "RO": "RO"})
        Object name (as in the model's trials and the decisions) -> marker name of its centre.
    library_path : str (default: "" = ``model_path``)
        With a deployed folder: the folder of the library the mode runs on (the regression-trained one for
        ``paper``, the deployed configuration's otherwise), absolute.
    """

    model_path: str
    mode: str = "paper"
    upsilon: float = 1.9
    rollout_rate_hz: float = 30.0
    rollout_horizon: float = 0.2
    mode_params: dict = field(default_factory=dict)
    wrist_marker: str = "wrist"
    objects: dict = field(default_factory=lambda: {"LO": "LO", "RO": "RO"})
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    input: InputParams = field(default_factory=InputParams)
    gates: GateParams = field(default_factory=GateParams)
    frames: FrameParams = field(default_factory=FrameParams)
    output: OutputParams = field(default_factory=OutputParams)
    diagnostics: DiagnosticsParams = field(default_factory=DiagnosticsParams)
    library_path: str = ""

    @property
    def model_folder(self) -> Path:
        """Folder of the behaviour library the node loads: ``model_path`` resolved (relative paths against the
        package root), or in a deployed folder the library of the mode (``library_path``)."""
        return resolve_path(self.library_path or self.model_path)


def resolve_path(path: str) -> Path:
    """Absolute path of ``path`` (``~`` expanded; relative paths are taken from the package root)."""
    return paths.share_path(path)


def ros_key(dotted: str) -> str:
    """``segmentation.speed_threshold`` -> ``~segmentation/speed_threshold`` (the name as set with rosparam)."""
    return "~" + dotted.replace(".", "/") if dotted else "~"


def _error(dotted: str, reason: str) -> ParameterError:
    return ParameterError(ros_key(dotted), reason)


_TERSE = (
    (r"^Input should be greater than or equal to ", "must be >= "),
    (r"^Input should be greater than ", "must be > "),
    (r"^Input should be less than or equal to ", "must be <= "),
    (r"^Input should be less than ", "must be < "),
    (r"^Input should be a finite number", "must be finite"),
    (r"^String should have at least 1 character", "must not be empty"),
    (r"^String should match pattern '\^\\S\+\$'", "must be a name without spaces"),
    (r"^Input should be ", "must be "),
)


def _terse(reason: str) -> str:
    """pydantic's wording made short: 'Input should be greater than or equal to 1' -> 'must be >= 1'."""
    for pattern, repl in _TERSE:
        out, n = re.subn(pattern, repl, reason, count=1)
        if n:
            return out
    return reason


def _objects(v: Any) -> dict:
    """Object name -> marker name, from a list of names (marker = object name) or a mapping."""
    where = "markers.objects"

    def name(x, key: str) -> str:
        if not isinstance(x, str) or not x.strip() or any(c.isspace() for c in x):
            raise _error(key, f"must be a non-empty name without spaces (got {x!r})")
        return x

    if isinstance(v, Mapping):
        out = {name(k, where): name(m, f"{where}.{k}") for k, m in v.items()}
    elif isinstance(v, list | tuple):
        names = [name(k, f"{where}.{i}") for i, k in enumerate(v)]
        if len(set(names)) != len(names):
            raise _error(where, f"lists an object twice ({names})")
        out = {k: k for k in names}
    else:
        raise _error(where, f"must be a list of object names or a mapping object -> marker name (got {v!r})")
    if not out:
        raise _error(where, "must name at least one object")
    markers = list(out.values())
    if len(set(markers)) != len(markers):
        raise _error(where, f"maps two objects to the same marker ({out})")
    return out


def _deployed(tree: _Tree, raw: Mapping) -> tuple[str, float, dict, str]:
    """(mode, upsilon, mode_params, library folder) in force: a deployed ``~model_path`` (``deployment.json``)
    gives its configuration when ``~mode`` is not set, and its during-motion reject configuration when ``~mode`` is
    ``fused_reject`` (``~upsilon`` and ``~mode_params`` given override its threshold and parameters); with another
    ``~mode`` set, the library of that mode; any other folder gives the parameters as set ("" = the folder
    itself)."""
    from dmp_recognition.recognition import deployment as dp

    folder = resolve_path(tree.model_path)
    given = {str(k): v for k, v in tree.mode_params.items()}
    if not dp.is_deployment(folder):
        return tree.mode, float(tree.upsilon), given, ""
    try:
        dep = dp.Deployment.load(folder)
    except (dp.ModelFormatError, OSError) as exc:
        raise _error("model_path", f"{tree.model_path!r}: {exc}") from None
    which = dep.which(tree.mode if "mode" in raw else None)
    if which is None or which == "paper":  # paper mode, or a mode the folder has no configuration of: its library
        library = dep.library_folder(which or "deployed")
        return tree.mode, float(tree.upsilon), given, str(library.resolve())
    conf = dep.node_parameters(which)
    upsilon = float(tree.upsilon) if "upsilon" in raw else float(conf["upsilon"])
    return conf["mode"], upsilon, {**conf["mode_params"], **given}, conf["model_path"]


def _mode_params(mode: str, given: dict) -> dict:
    mp = dict(given)
    if mode == "paper" and mp:
        raise _error("mode_params", f"{sorted(mp)} given, but mode 'paper' takes none (its only parameter is ~upsilon)")
    if "threshold" in mp:
        raise _error("mode_params.threshold", "set the threshold with ~upsilon")
    for key in ("calibration", "onset_prior", "rest_check", "templates", "reject_curve"):  # files: package-relative
        if isinstance(mp.get(key), str):
            mp[key] = str(resolve_path(mp[key]))
    return mp


def _check_consistency(p: RecognizerParams) -> None:
    """Relations between keys that no single range expresses."""
    if p.wrist_marker in p.objects.values():
        raise _error("markers.wrist", f"{p.wrist_marker!r} is also an object marker ({p.objects})")
    ip, fp, g = p.input, p.frames, p.gates
    if ip.status_channel and ip.status_channel == ip.channel:
        raise _error("input.status_channel", f"must differ from ~input/channel ({ip.channel!r})")
    for obj in p.objects:
        if fp.object_prefix + obj in (fp.wrist, fp.world):
            raise _error(
                "frames.object_prefix",
                f"TF frame {fp.object_prefix + obj!r} of object {obj!r} clashes with ~frames/wrist or ~frames/world",
            )
    if fp.world and fp.world == fp.wrist:
        raise _error("frames.world", "must differ from ~frames/wrist")
    period = 1.0 / float(p.input.expected_rate_hz)
    if g.min_frame_interval is not None and g.min_frame_interval >= period:
        raise _error(
            "gates.min_frame_interval",
            f"{g.min_frame_interval:g} s would drop every frame of the {p.input.expected_rate_hz:g} Hz stream "
            f"~input/expected_rate_hz promises (period {period:.4g} s); lower it, or leave it unset (automatic: "
            f"half the frame period, at most {AUTO_MIN_FRAME_INTERVAL_S:g} s)",
        )
    if not all(lo < hi for lo, hi in zip(g.workspace_min, g.workspace_max)):
        raise _error(
            "gates.workspace_max",
            f"must exceed ~gates/workspace_min on every axis (got {list(g.workspace_min)} .. {list(g.workspace_max)})",
        )


def load_params(raw: Mapping | None) -> RecognizerParams:
    """Validate the node's private parameter tree and build :class:`RecognizerParams`.

    Parameters
    ----------
    raw : mapping
        ``rospy.get_param("~")``: nested dicts as in ``config/recognizer.yaml``.

    Raises
    ------
    ParameterError
        One line naming the parameter and what is wrong (missing model path, unknown key, wrong type, out of
        range, inconsistent marker names).
    """
    try:
        tree = schema.validate(_Tree, {k: v for k, v in (raw or {}).items() if k not in FOREIGN_KEYS})
    except schema.ConfigError as err:
        reason = err.reason
        last = err.key.rsplit(".", 1)[-1]
        if (reason.startswith("missing required key") and last.isdigit()) or reason.startswith("needs 3 values"):
            key = err.key.rsplit(".", 1)[0] if last.isdigit() else err.key
            err = schema.ConfigError(key, "needs 3 values (x, y, z), metres")
            reason = err.reason
        reason = _terse(reason)
        if reason.startswith("unknown key"):
            reason = (
                "unknown parameter (a typo? the keys are documented in config/recognizer.yaml; if an earlier "
                f"run left it on the master: rosparam delete <node>/{err.key.replace('.', '/')})"
            )
        raise _error(err.key, reason) from None
    if not tree.model_path:
        raise ParameterError(
            "~model_path is required: the folder of a trained behaviour library (metadata.json + "
            "weights.pt), e.g. $(find dmp_recognition)/test/data/model_reaching; train one "
            "with 'python -m dmp_recognition.cli.train --generate --out <folder>'"
        )
    mode, upsilon, given, library_path = _deployed(tree, raw or {})
    p = RecognizerParams(
        model_path=tree.model_path,
        mode=mode,
        upsilon=upsilon,
        rollout_rate_hz=float(tree.rollout_rate_hz),
        rollout_horizon=float(tree.rollout_horizon),
        mode_params=_mode_params(mode, given),
        library_path=library_path,
        wrist_marker=tree.markers.wrist,
        objects=_objects(tree.markers.objects),
        segmentation=tree.segmentation,
        input=tree.input,
        gates=tree.gates,
        frames=tree.frames,
        output=tree.output,
        diagnostics=tree.diagnostics,
    )
    _check_consistency(p)
    return p


def check_model_folder(params: RecognizerParams) -> Path:
    """The resolved model folder; raises :class:`ParameterError` if it is not a folder with ``metadata.json``."""
    folder = params.model_folder
    if not folder.is_dir():
        raise _error("model_path", f"{params.model_path!r}: no such folder ({folder})")
    if not (folder / "metadata.json").is_file():
        raise _error("model_path", f"{params.model_path!r}: {folder} has no metadata.json; not a model folder")
    return folder


def effective_tree(p: RecognizerParams) -> dict:
    """The parameters in force as a parameter tree (what the node writes back to its private namespace, so that
    tools reading the master see the defaults too); keys whose value is None (a rule switched off) are left out,
    since the ROS parameter server cannot hold None."""

    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items() if x is not None}
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        return v

    tree = {
        "model_path": p.model_path,
        "mode": p.mode,
        "upsilon": p.upsilon,
        "rollout_rate_hz": p.rollout_rate_hz,
        "rollout_horizon": p.rollout_horizon,
        "mode_params": dict(p.mode_params),
        "markers": {"wrist": p.wrist_marker, "objects": dict(p.objects)},
    }
    for name in ("segmentation", "input", "gates", "frames", "output", "diagnostics"):
        tree[name] = schema.to_dict(getattr(p, name))
    return plain(tree)


def default_tree() -> dict:
    """The default parameter tree (what ``config/recognizer.yaml`` documents), as plain builtins."""
    return schema.to_dict(_Tree())


__all__ = [
    "DiagnosticsParams",
    "FrameParams",
    "GateParams",
    "InputParams",
    "MarkerParams",
    "OutputParams",
    "ParameterError",
    "RecognizerParams",
    "SegmentationParams",
    "check_model_folder",
    "default_tree",
    "effective_tree",
    "load_params",
    "package_root",
    "resolve_path",
    "ros_key",
]
