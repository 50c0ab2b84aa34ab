"""Parameters of the recognizer node: the private ROS parameter tree (``config/recognizer.yaml``) ->
:class:`RecognizerParams`, validated at start-up.

No rospy here: :func:`load_params` takes the mapping ``rospy.get_param("~")`` returns, so the validation is
tested without a ROS master. Every key is documented in ``config/recognizer.yaml``; unknown keys are errors
(a typo must not silently fall back to a default), missing keys take the defaults below, and every value is
checked for type and range. Units: metres, seconds, Hz, m/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

TIME_SOURCES = ("auto", "device", "host")
STAMP_SOURCES = ("host", "receive")
DEFAULT_FRAMES_CHANNEL = "VZ4000_FRAMES"   # config/vz4000.yaml lcm.frames_channel
DEFAULT_STATUS_CHANNEL = "VZ4000_STATUS"   # config/vz4000.yaml lcm.status_channel
# keys of the private namespace that belong to libraries the node uses, not to this schema
FOREIGN_KEYS = ("diagnostic_period", "reconfigure")  # updater period; dynamic_reconfigure's ~reconfigure/


class ParameterError(ValueError):
    """A recognizer node parameter is missing, unknown, of the wrong type or out of range."""


def package_root() -> Path:
    """The package's share folder (package.xml, config/, models/): source tree, devel or install space."""
    from dmp_recognition.paths import package_root as root

    return root()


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
        Seconds after which an episode ends without a rest.
    track_loss_reset : float or None (default: 0.15)
        While idle, a wrist that reappears after being invisible for more than this many seconds starts a fresh
        motion history (the velocity estimate would otherwise span the jump, e.g. the actor returning to the
        start pose out of view, and fake an onset). None disables the rule.
    """

    speed_threshold: float = 0.05
    confirm_frames: int = 3
    rest_duration: float = 0.3
    velocity_window: int = 5
    max_episode_duration: float = 5.0
    track_loss_reset: float | None = 0.15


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
    object_hold : float (default: 10.0)
        Seconds an occluded object marker keeps its last visible position.
    queue_size : int (default: 1000)
        Frames buffered between the LCM thread and the recognizer thread; when full the oldest is dropped.
    expected_rate_hz : float (default: 30.0)
        Input rate the diagnostics expect.
    """

    lcm_url: str = ""
    source: str = "lcm"
    topic: str = "marker_frames"
    channel: str = DEFAULT_FRAMES_CHANNEL
    status_channel: str = DEFAULT_STATUS_CHANNEL
    time_source: str = "auto"
    time_reset_threshold: float = 1.0
    object_hold: float = 10.0
    queue_size: int = 1000
    expected_rate_hz: float = 30.0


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

    world: str = ""
    wrist: str = "wrist"
    object_prefix: str = "object_"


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
        Highest rate of ``~visualization``.
    path_points : int (default: 300)
        Longest observed path drawn (frames).
    lookahead : float (default: 0.5)
        Seconds of each hypothesis' simulated path drawn beyond the current time.
    line_width, object_scale : float (default: 0.005, 0.05)
        rviz line width and object sphere diameter, metres.
    queue_size : int (default: 100)
        rospy publisher queue size.
    """

    stamp_source: str = "host"
    tf: bool = True
    marker_frames: bool = True
    visualization: bool = True
    visualization_rate_hz: float = 10.0
    path_points: int = 300
    lookahead: float = 0.5
    line_width: float = 0.005
    object_scale: float = 0.05
    queue_size: int = 100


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

    hardware_id: str = "vz4000"
    window: float = 5.0
    rate_tolerance: float = 0.2
    stale_timeout: float = 1.0
    check_input_latency: bool = True
    late_threshold: float = 0.05
    latency_warn: float = 0.01
    occlusion_warn: float = 0.2


@dataclass
class RecognizerParams:
    """All parameters of the recognizer node (see ``config/recognizer.yaml``).

    Attributes
    ----------
    model_path : str
        Folder of a trained behaviour library (absolute, or relative to the package root). Required.
    mode : str (default: "paper")
        Recognizer mode (:func:`dmp_recognition.ros.recognizer_node.make_recognizer`).
    upsilon : float (default: 1.9)
        Decision threshold of the ratio rule (>= 1; .inf never decides).
    rollout_rate_hz : float (default: 30.0)
        Sampling rate of the simulated behaviours, Hz (paper mode: the mocap rate).
    rollout_horizon : float (default: 1.0)
        Seconds simulated at onset; extended on demand. A latency knob only: results do not depend on it.
    mode_params : dict (default: {})
        Parameters of a mode other than ``paper`` (:mod:`dmp_recognition.recognition.modes`), e.g.
        ``{horizon: 3, leads: all}`` for ``reanchored``; relative ``calibration``, ``onset_prior`` and
        ``rest_check`` paths are taken from the package root. The threshold is always ``upsilon``.
    wrist_marker : str (default: "wrist")
        Marker name of the wrist (the recognised end-effector).
    objects : dict of str to str (default: {"LO": "LO", "RO": "RO"})
        Object name (as in the model's trials and the decisions) -> marker name of its centre.
    """

    model_path: str
    mode: str = "paper"
    upsilon: float = 1.9
    rollout_rate_hz: float = 30.0
    rollout_horizon: float = 1.0
    mode_params: dict = field(default_factory=dict)
    wrist_marker: str = "wrist"
    objects: dict = field(default_factory=lambda: {"LO": "LO", "RO": "RO"})
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    input: InputParams = field(default_factory=InputParams)
    frames: FrameParams = field(default_factory=FrameParams)
    output: OutputParams = field(default_factory=OutputParams)
    diagnostics: DiagnosticsParams = field(default_factory=DiagnosticsParams)

    @property
    def model_folder(self) -> Path:
        """``model_path`` resolved (relative paths against the package root)."""
        return resolve_path(self.model_path)


def resolve_path(path: str) -> Path:
    """Absolute path of ``path`` (``~`` expanded; relative paths are taken from the package root)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else package_root() / p


# ---------------------------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------------------------
def _section(d, where: str, keys: tuple) -> dict:
    if d is None:
        return {}
    if not isinstance(d, Mapping):
        raise ParameterError(f"~{where} must be a mapping of parameters, got {type(d).__name__} {d!r}")
    unknown = sorted(str(k) for k in d if k not in keys)
    if unknown:
        raise ParameterError(f"unknown parameter(s) {', '.join('~' + _join(where, k) for k in unknown)}; "
                             f"known under ~{where or '(root)'}: {', '.join(keys)}")
    return dict(d)


def _join(where: str, key: str) -> str:
    return f"{where}/{key}" if where else key


def _num(d: dict, key: str, default, where: str, *, integer: bool = False, minimum: float | None = None,
         exclusive: bool = False, maximum: float | None = None, allow_none: bool = False, allow_inf: bool = False):
    name = "~" + _join(where, key)
    if key not in d:
        return default
    v = d[key]
    if v is None or (isinstance(v, str) and v.strip().lower() in ("", "none", "null")):
        if allow_none:
            return None
        raise ParameterError(f"{name} must be a number, got {v!r}")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        if isinstance(v, str):
            try:
                v = float(v)
            except ValueError:
                raise ParameterError(f"{name} must be a number, got the string {d[key]!r}") from None
        else:
            raise ParameterError(f"{name} must be a number, got {type(v).__name__} {v!r}")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise ParameterError(f"{name} must be an integer, got {v!r}")
        v = int(v)
    else:
        v = float(v)
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    if minimum is not None and (v <= minimum if exclusive else v < minimum):
        raise ParameterError(f"{name} must be {'>' if exclusive else '>='} {minimum:g}, got {v!r}")
    if maximum is not None and v > maximum:
        raise ParameterError(f"{name} must be <= {maximum:g}, got {v!r}")
    return v


def _str(d: dict, key: str, default, where: str, *, choices: tuple | None = None, nonempty: bool = False):
    name = "~" + _join(where, key)
    if key not in d:
        v = default
    else:
        v = d[key]
        if v is None:
            v = ""
        if not isinstance(v, str):
            raise ParameterError(f"{name} must be a string, got {type(v).__name__} {v!r}")
    if nonempty and not v.strip():
        raise ParameterError(f"{name} must not be empty")
    if choices is not None and v not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(choices)}, got {v!r}")
    return v


def _bool(d: dict, key: str, default: bool, where: str) -> bool:
    name = "~" + _join(where, key)
    if key not in d:
        return default
    v = d[key]
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    raise ParameterError(f"{name} must be true or false, got {v!r}")


def _name(v, where: str) -> str:
    if not isinstance(v, str) or not v.strip() or any(c.isspace() for c in v):
        raise ParameterError(f"{where} must be a non-empty name without spaces, got {v!r}")
    return v


def _objects(v, where: str) -> dict:
    """Object name -> marker name, from a list of names (marker = object name) or a mapping."""
    if isinstance(v, Mapping):
        out = {_name(k, f"{where} key"): _name(m, f"{where}/{k}") for k, m in v.items()}
    elif isinstance(v, (list, tuple)):
        names = [_name(k, f"{where}[{i}]") for i, k in enumerate(v)]
        if len(set(names)) != len(names):
            raise ParameterError(f"{where} lists an object twice: {names}")
        out = {k: k for k in names}
    else:
        raise ParameterError(f"{where} must be a list of object names or a mapping object -> marker name, got {v!r}")
    if not out:
        raise ParameterError(f"{where} must name at least one object")
    markers = list(out.values())
    if len(set(markers)) != len(markers):
        raise ParameterError(f"{where} maps two objects to the same marker: {out}")
    return out


# ---------------------------------------------------------------------------------------------------------------
# the schema
# ---------------------------------------------------------------------------------------------------------------
ROOT_KEYS = ("model_path", "mode", "mode_params", "upsilon", "rollout_rate_hz", "rollout_horizon", "markers",
             "segmentation",
             "input", "frames", "output", "diagnostics") + FOREIGN_KEYS


def load_params(raw: Mapping | None) -> RecognizerParams:
    """Validate the node's private parameter tree and build :class:`RecognizerParams`.

    Parameters
    ----------
    raw : mapping
        ``rospy.get_param("~")``: nested dicts as in ``config/recognizer.yaml``.

    Raises
    ------
    ParameterError
        With a message naming the parameter and what is wrong (missing model path, unknown key, wrong type,
        out of range, inconsistent marker names).
    """
    d = _section(raw or {}, "", ROOT_KEYS)
    model_path = _str(d, "model_path", "", "")
    if not model_path.strip():
        raise ParameterError("~model_path is required: the folder of a trained behaviour library (metadata.json + "
                             "weights.pt), e.g. $(find dmp_recognition)/test/data/model_reaching; train one with "
                             "'python -m dmp_recognition.cli.train --generate --out <folder>'")
    p = RecognizerParams(model_path=model_path)
    p.mode = _str(d, "mode", p.mode, "", nonempty=True).strip()
    p.upsilon = _num(d, "upsilon", p.upsilon, "", minimum=1.0, allow_inf=True)
    p.rollout_rate_hz = _num(d, "rollout_rate_hz", p.rollout_rate_hz, "", minimum=0.0, exclusive=True)
    p.rollout_horizon = _num(d, "rollout_horizon", p.rollout_horizon, "", minimum=0.0, exclusive=True)
    mp = d.get("mode_params") or {}
    if not isinstance(mp, Mapping):
        raise ParameterError(f"~mode_params must be a mapping of the mode's parameters, got {mp!r}")
    p.mode_params = {str(k): v for k, v in mp.items()}
    if p.mode == "paper" and p.mode_params:
        raise ParameterError(f"~mode_params {sorted(p.mode_params)} given, but mode 'paper' takes none "
                             "(its only parameter is ~upsilon)")
    if "threshold" in p.mode_params:
        raise ParameterError("~mode_params/threshold: set the threshold with ~upsilon")
    for key in ("calibration", "onset_prior", "rest_check"):  # model files: package:// or relative paths
        if isinstance(p.mode_params.get(key), str):
            p.mode_params[key] = str(resolve_path(p.mode_params[key]))

    m = _section(d.get("markers"), "markers", ("wrist", "objects"))
    p.wrist_marker = _name(m.get("wrist", p.wrist_marker), "~markers/wrist")
    if "objects" in m:
        p.objects = _objects(m["objects"], "~markers/objects")
    if p.wrist_marker in p.objects.values():
        raise ParameterError(f"~markers/wrist {p.wrist_marker!r} is also an object marker ({p.objects})")

    w = "segmentation"
    s = _section(d.get(w), w, ("speed_threshold", "confirm_frames", "rest_duration", "velocity_window",
                               "max_episode_duration", "track_loss_reset"))
    sp = SegmentationParams()
    sp.speed_threshold = _num(s, "speed_threshold", sp.speed_threshold, w, minimum=0.0, exclusive=True)
    sp.confirm_frames = _num(s, "confirm_frames", sp.confirm_frames, w, integer=True, minimum=1)
    sp.rest_duration = _num(s, "rest_duration", sp.rest_duration, w, minimum=0.0)
    sp.velocity_window = _num(s, "velocity_window", sp.velocity_window, w, integer=True, minimum=2)
    sp.max_episode_duration = _num(s, "max_episode_duration", sp.max_episode_duration, w, minimum=0.0,
                                   exclusive=True)
    sp.track_loss_reset = _num(s, "track_loss_reset", sp.track_loss_reset, w, minimum=0.0, exclusive=True,
                               allow_none=True)
    p.segmentation = sp

    w = "input"
    i = _section(d.get(w), w, ("lcm_url", "source", "topic", "channel", "status_channel", "time_source",
                               "time_reset_threshold", "object_hold", "queue_size", "expected_rate_hz"))
    ip = InputParams()
    ip.lcm_url = _str(i, "lcm_url", ip.lcm_url, w).strip()
    ip.source = _str(i, "source", ip.source, w, choices=("lcm", "ros"))
    ip.topic = _str(i, "topic", ip.topic, w, nonempty=True).strip()
    ip.channel = _str(i, "channel", ip.channel, w, nonempty=True).strip()
    ip.status_channel = _str(i, "status_channel", ip.status_channel, w).strip()
    if ip.status_channel and ip.status_channel == ip.channel:
        raise ParameterError(f"~input/status_channel must differ from ~input/channel ({ip.channel!r})")
    ip.time_source = _str(i, "time_source", ip.time_source, w, choices=TIME_SOURCES)
    ip.time_reset_threshold = _num(i, "time_reset_threshold", ip.time_reset_threshold, w, minimum=0.0,
                                   exclusive=True)
    ip.object_hold = _num(i, "object_hold", ip.object_hold, w, minimum=0.0, allow_inf=True)
    ip.queue_size = _num(i, "queue_size", ip.queue_size, w, integer=True, minimum=1)
    ip.expected_rate_hz = _num(i, "expected_rate_hz", ip.expected_rate_hz, w, minimum=0.0, exclusive=True)
    p.input = ip

    w = "frames"
    f = _section(d.get(w), w, ("world", "wrist", "object_prefix"))
    fp = FrameParams()
    fp.world = _str(f, "world", fp.world, w).strip()
    fp.wrist = _name(f.get("wrist", fp.wrist), "~frames/wrist")
    fp.object_prefix = _str(f, "object_prefix", fp.object_prefix, w).strip()
    for obj in p.objects:
        if fp.object_prefix + obj in (fp.wrist, fp.world):
            raise ParameterError(f"TF frame {fp.object_prefix + obj!r} of object {obj!r} clashes with "
                                 f"~frames/wrist or ~frames/world")
    if fp.world and fp.world == fp.wrist:
        raise ParameterError("~frames/world and ~frames/wrist must differ")
    p.frames = fp

    w = "output"
    o = _section(d.get(w), w, ("stamp_source", "tf", "marker_frames", "visualization", "visualization_rate_hz",
                               "path_points", "lookahead", "line_width", "object_scale", "queue_size"))
    op = OutputParams()
    op.stamp_source = _str(o, "stamp_source", op.stamp_source, w, choices=STAMP_SOURCES)
    op.tf = _bool(o, "tf", op.tf, w)
    op.marker_frames = _bool(o, "marker_frames", op.marker_frames, w)
    op.visualization = _bool(o, "visualization", op.visualization, w)
    op.visualization_rate_hz = _num(o, "visualization_rate_hz", op.visualization_rate_hz, w, minimum=0.0,
                                    exclusive=True)
    op.path_points = _num(o, "path_points", op.path_points, w, integer=True, minimum=2)
    op.lookahead = _num(o, "lookahead", op.lookahead, w, minimum=0.0)
    op.line_width = _num(o, "line_width", op.line_width, w, minimum=0.0, exclusive=True)
    op.object_scale = _num(o, "object_scale", op.object_scale, w, minimum=0.0, exclusive=True)
    op.queue_size = _num(o, "queue_size", op.queue_size, w, integer=True, minimum=1)
    p.output = op

    w = "diagnostics"
    g = _section(d.get(w), w, ("hardware_id", "window", "rate_tolerance", "stale_timeout", "check_input_latency",
                               "late_threshold", "latency_warn", "occlusion_warn"))
    gp = DiagnosticsParams()
    gp.hardware_id = _str(g, "hardware_id", gp.hardware_id, w, nonempty=True)
    gp.window = _num(g, "window", gp.window, w, minimum=0.0, exclusive=True)
    gp.rate_tolerance = _num(g, "rate_tolerance", gp.rate_tolerance, w, minimum=0.0, exclusive=True, maximum=1.0)
    gp.stale_timeout = _num(g, "stale_timeout", gp.stale_timeout, w, minimum=0.0, exclusive=True)
    gp.check_input_latency = _bool(g, "check_input_latency", gp.check_input_latency, w)
    gp.late_threshold = _num(g, "late_threshold", gp.late_threshold, w, minimum=0.0, exclusive=True)
    gp.latency_warn = _num(g, "latency_warn", gp.latency_warn, w, minimum=0.0, exclusive=True)
    gp.occlusion_warn = _num(g, "occlusion_warn", gp.occlusion_warn, w, minimum=0.0, maximum=1.0)
    p.diagnostics = gp
    if "diagnostic_period" in d:
        _num(d, "diagnostic_period", 1.0, "", minimum=0.0, exclusive=True)
    return p


def check_model_folder(params: RecognizerParams) -> Path:
    """The resolved model folder; raises :class:`ParameterError` if it is not a folder with ``metadata.json``."""
    folder = params.model_folder
    if not folder.is_dir():
        raise ParameterError(f"~model_path {params.model_path!r}: no such folder ({folder})")
    if not (folder / "metadata.json").is_file():
        raise ParameterError(f"~model_path {params.model_path!r}: {folder} has no metadata.json; not a model folder")
    return folder
