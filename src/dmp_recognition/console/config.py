"""Configuration of the operator console: ``config/console.yaml`` -> :class:`ConsoleConfig`, validated.

No rospy or LCM here. Unknown keys are errors (a typo must not fall back to a default silently); every value is
checked for type and range. Units: seconds, Hz, m/s, metres. Relative paths are resolved from the package
root (:func:`resolve_path`). The recording section can defer its LCM URL, channel and marker roles to the
VZ4000 driver's configuration (:func:`recording_source`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml


class ConsoleConfigError(ValueError):
    """The console configuration (file or command line) is unreadable, has an unknown key or a bad value."""


def package_root() -> Path:
    """The package's share folder (package.xml, config/): source tree, devel or install space."""
    from dmp_recognition.paths import package_root as root

    return root()


def default_config_path() -> Path:
    """``config/console.yaml`` of the package."""
    return package_root() / "config" / "console.yaml"


def resolve_path(path: str | Path) -> Path:
    """Absolute path of ``path`` (``~`` expanded; relative paths are taken from the package root)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else package_root() / p


@dataclass
class RosSection:
    """Names and timeouts of the ROS side (see ``config/console.yaml``; times in seconds)."""

    recognizer_node: str = "/recognizer"
    controller_node: str = "/icub_controller"
    joint_states_topic: str = "/joint_states"
    diagnostics_topic: str = "/diagnostics"
    node_name: str = "operator_console"
    service_timeout: float = 2.0
    load_model_timeout: float = 20.0
    health_period: float = 1.0
    health_timeout: float = 0.5

    def recognizer(self, name: str) -> str:
        """Resolved name of the recognizer's private topic / service ``name`` (e.g. ``/recognizer/signals``)."""
        return f"{self.recognizer_node.rstrip('/')}/{name}"

    def controller(self, name: str) -> str:
        """Resolved name of the controller's private topic / service ``name`` (e.g. ``/icub_controller/arm``)."""
        return f"{self.controller_node.rstrip('/')}/{name}"


@dataclass
class DisplaySection:
    """Redraw rate (Hz), measurement windows (s), sizes."""

    refresh_rate: float = 30.0
    panel_rate: float = 10.0
    rate_window: float = 2.0
    stale_after: float = 1.0
    log_lines: int = 2000
    expected_rate: float = 30.0
    max_joints: int = 24


@dataclass
class EpisodeSection:
    """Fallbacks for the recognizer's segmentation parameters (s)."""

    rest_duration: float = 0.3
    max_episode_duration: float = 5.0


@dataclass
class RecordingParameters:
    """How a demonstration is cut from the stream (units: s, m/s): shared by the ``recording`` section of
    ``config/console.yaml`` and the recorder's settings."""

    split: str | None = "train"
    speed_threshold: float = 0.05
    confirm_frames: int = 3
    rest_duration: float = 0.3
    velocity_window: int = 5
    pre_roll: float = 1.0
    post_roll: float = 0.3
    pad: float = 0.5
    min_motion: float = 0.3
    wait_timeout: float = 60.0
    max_motion: float = 10.0
    no_frames_timeout: float = 2.0
    keep_raw_log: bool = True


@dataclass
class RecordingSection(RecordingParameters):
    """Recording of demonstrations from the LCM marker stream (see ``config/console.yaml``)."""

    folder: str = "build/recordings/console"
    vz4000_config: str = "config/vz4000.yaml"
    lcm_url: str | None = None
    channel: str | None = None
    wrist: str | None = None
    objects: list | None = None
    behaviours: list = field(default_factory=lambda: ["R", "D", "L"])
    min_per_class: int = 30


@dataclass
class TrainingSection:
    """Retraining of the behaviour library (hyper-parameters of
    :class:`~dmp_recognition.dmp.library.BehaviourLibrary`)."""

    models_folder: str = "build/models/console"
    split: str = "train"
    max_epochs: int = 3000
    rollout_epochs: int = 0
    hidden: list = field(default_factory=lambda: [32, 32])
    seed: int = 0
    switch: bool = True


@dataclass
class ConsoleConfig:
    """Complete console configuration."""

    ros: RosSection = field(default_factory=RosSection)
    display: DisplaySection = field(default_factory=DisplaySection)
    episodes: EpisodeSection = field(default_factory=EpisodeSection)
    recording: RecordingSection = field(default_factory=RecordingSection)
    training: TrainingSection = field(default_factory=TrainingSection)
    source_path: str | None = None


_SECTIONS = {"ros": RosSection, "display": DisplaySection, "episodes": EpisodeSection,
             "recording": RecordingSection, "training": TrainingSection}
_POSITIVE = {"service_timeout", "load_model_timeout", "health_period", "health_timeout", "refresh_rate", "panel_rate",
             "rate_window", "stale_after", "log_lines", "expected_rate", "max_joints", "rest_duration",
             "max_episode_duration", "speed_threshold", "confirm_frames", "wait_timeout", "max_motion",
             "no_frames_timeout", "max_epochs", "min_per_class"}
_NONNEG = {"pre_roll", "post_roll", "pad", "min_motion", "rollout_epochs"}
_SPLITS = ("train", "test")


def _check_value(section: str, key: str, value, default):
    """``value`` of ``section.key`` checked against the type of its ``default`` and the key's range."""
    where = f"{section}.{key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConsoleConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, (int, float)):
        value = _check_number(where, value, default)
    elif isinstance(default, list) or key == "objects":
        return _check_list(where, key, value)
    else:  # str or optional str
        if value is None and (default is None or (section, key) == ("recording", "split")):
            return None
        if not isinstance(value, str) or not value:
            raise ConsoleConfigError(f"{where} must be a non-empty string, got {value!r}")
    _check_range(where, section, key, value)
    return value


def _check_number(where: str, value, default: int | float) -> int | float:
    """An integer where ``default`` is one, else a finite number (as float); booleans are neither."""
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConsoleConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConsoleConfigError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _check_list(where: str, key: str, value) -> list | None:
    """A list of positive integers (``hidden``) or of non-empty names; ``objects`` may be None."""
    if value is None and key == "objects":
        return None
    if not isinstance(value, list):
        raise ConsoleConfigError(f"{where} must be a list, got {value!r}")
    if key == "hidden":
        if not value or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value):
            raise ConsoleConfigError(f"{where} must be a non-empty list of positive integers, got {value!r}")
    elif not all(isinstance(v, str) and v for v in value):
        raise ConsoleConfigError(f"{where} must be a list of non-empty names, got {value!r}")
    return list(value)


def _check_range(where: str, section: str, key: str, value) -> None:
    """Ranges of the numbers, global ROS names and split names (``value`` already has the right type)."""
    if key in _POSITIVE and value <= 0:
        raise ConsoleConfigError(f"{where} must be > 0, got {value!r}")
    if key in _NONNEG and value < 0:
        raise ConsoleConfigError(f"{where} must be >= 0, got {value!r}")
    if key == "velocity_window" and value < 2:
        raise ConsoleConfigError(f"{where} must be >= 2, got {value!r}")
    if key in ("recognizer_node", "controller_node", "joint_states_topic", "diagnostics_topic") and \
            not value.startswith("/"):
        raise ConsoleConfigError(f"{where} must be a global ROS name starting with '/', got {value!r}")
    if section == "recording" and key == "split" and value not in _SPLITS:
        raise ConsoleConfigError(f"{where} must be train, test or null, got {value!r}")
    if section == "training" and key == "split" and value not in (*_SPLITS, "all"):
        raise ConsoleConfigError(f"{where} must be train, test or all, got {value!r}")


def config_from_dict(data: dict | None, source_path: str | None = None) -> ConsoleConfig:
    """Validated :class:`ConsoleConfig` from a mapping shaped like ``config/console.yaml``.

    Raises
    ------
    ConsoleConfigError
        Unknown section or key, wrong type, value out of range.
    """
    data = data or {}
    if not isinstance(data, dict):
        raise ConsoleConfigError(f"the console configuration must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ConsoleConfigError(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(_SECTIONS)}")
    cfg = ConsoleConfig(source_path=source_path)
    for name, cls in _SECTIONS.items():
        given = data.get(name) or {}
        if not isinstance(given, dict):
            raise ConsoleConfigError(f"section {name} must be a mapping, got {given!r}")
        section = getattr(cfg, name)
        known = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(given) - known)
        if bad:
            raise ConsoleConfigError(f"unknown key(s) {', '.join(name + '.' + k for k in bad)}; known under "
                                     f"{name}: {', '.join(sorted(known))}")
        for key, value in given.items():
            setattr(section, key, _check_value(name, key, value, getattr(section, key)))
    if cfg.ros.health_timeout >= cfg.ros.health_period:
        raise ConsoleConfigError("ros.health_timeout must be shorter than ros.health_period")
    return cfg


def merge(base: dict, overrides: dict) -> dict:
    """Recursive dict merge (``overrides`` wins); returns a new dict."""
    out = dict(base)
    for k, v in (overrides or {}).items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> ConsoleConfig:
    """Load ``path`` (default :func:`default_config_path`), apply ``overrides`` (same nesting) and validate.

    Raises
    ------
    ConsoleConfigError
        File unreadable, invalid YAML, unknown key, bad value (the message names the file).
    """
    path = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConsoleConfigError(f"cannot read console configuration {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ConsoleConfigError(f"{path}: invalid YAML: {exc}") from exc
    if data is not None and not isinstance(data, dict):
        raise ConsoleConfigError(f"{path}: top level must be a mapping")
    try:
        return config_from_dict(merge(data or {}, overrides or {}), source_path=str(path))
    except ConsoleConfigError as exc:
        raise ConsoleConfigError(f"{path}: {exc}") from exc


@dataclass
class RecordingSource:
    """Where and what the recorder listens to (resolved from the console and VZ4000 configurations)."""

    lcm_url: str | None
    channel: str
    wrist: str
    objects: list


def recording_source(rec: RecordingSection, discovered: dict | None = None) -> RecordingSource:
    """LCM URL (None: LCM default), channel, wrist and object marker names of the recorder.

    Values given in the recording section win; then those ``discovered`` from the running recognizer
    (``lcm_url``, ``channel``, ``wrist``, ``objects`` of its ``~input`` and ``~markers`` parameters: the launch
    files give it a private LCM URL, which the recorder must share); the rest come from ``rec.vz4000_config``
    (the driver's ``lcm.url``, ``lcm.frames_channel``, the marker with role ``wrist`` and those with role
    ``object``).

    Raises
    ------
    ConsoleConfigError
        The VZ4000 configuration is needed but invalid, or names no wrist / object marker.
    """
    found = {k: v for k, v in (discovered or {}).items() if v}
    url = rec.lcm_url if rec.lcm_url is not None else found.get("lcm_url")
    channel = rec.channel or found.get("channel")
    wrist = rec.wrist or found.get("wrist")
    objects = rec.objects if rec.objects is not None else found.get("objects")
    need_driver = channel is None or wrist is None or objects is None or url is None
    if need_driver:
        from dmp_recognition.mocap.config import load_config as load_driver_config
        from dmp_recognition.mocap.errors import ConfigError

        try:
            drv = load_driver_config(resolve_path(rec.vz4000_config))
        except ConfigError as exc:
            raise ConsoleConfigError(f"recording.vz4000_config: {exc}") from exc
        url = url if url is not None else drv.lcm.url
        channel = channel or drv.lcm.frames_channel
        if wrist is None:
            try:
                wrist = drv.wrist.name
            except ConfigError as exc:
                raise ConsoleConfigError(f"recording.vz4000_config: {exc}") from exc
        if objects is None:
            objects = [m.name for m in drv.marker("object")]
    if not objects:
        raise ConsoleConfigError("recording: no object markers (set recording.objects or give markers with role "
                                 "object in the VZ4000 configuration)")
    assert channel is not None and wrist is not None  # need_driver filled both in
    return RecordingSource(lcm_url=url or None, channel=channel, wrist=wrist, objects=list(objects))
