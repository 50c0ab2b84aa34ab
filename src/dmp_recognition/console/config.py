"""Configuration of the operator console: ``config/console.yaml`` -> :class:`ConsoleConfig`, validated.

No rospy or LCM here. Unknown keys are errors (a typo must not fall back to a default silently); every value is
checked for type and range. Units: seconds, Hz, m/s, metres. Relative paths are resolved from the package
root (:func:`resolve_path`). The recording section can defer its LCM URL, channel and marker roles to the
VZ4000 driver's configuration (:func:`recording_source`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, Field
from pydantic_core import PydanticCustomError

from dmp_recognition import schema
from dmp_recognition.preprocessing import DEFAULT_SPEED_THRESHOLD, VELOCITY_WINDOW_FRAMES
from dmp_recognition.recognition import episodes as ep


class ConsoleConfigError(schema.ConfigError):
    """The console configuration (file or command line) is unreadable, has an unknown key or a bad value
    (one line: ``key: reason``; a :class:`~dmp_recognition.schema.ConfigError`)."""


def package_root() -> Path:
    """The package's share folder (package.xml, config/): source tree, devel or install space."""
    from dmp_recognition.paths import package_root as root

    return root()


def default_config_path() -> Path:
    """``config/console.yaml`` of the package."""
    from dmp_recognition.paths import config_dir

    return config_dir() / "console.yaml"


def resolve_path(path: str | Path) -> Path:
    """Absolute path of ``path`` (``~`` expanded; relative paths are taken from the package root)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else package_root() / p


Seconds = Annotated[float, Field(gt=0, le=3600)]
NonNegSeconds = Annotated[float, Field(ge=0, le=3600)]
Hz = Annotated[float, Field(gt=0, le=1000)]
Name = Annotated[str, Field(min_length=1)]


def _global_name(value: str) -> str:
    """``value`` when it is a global ROS name (starts with '/', no blanks), else a validation error."""
    if not value.startswith("/") or len(value) < 2 or any(c.isspace() for c in value):
        raise PydanticCustomError("ros_name", "must be a global ROS name starting with '/'")
    return value


GlobalName = Annotated[str, AfterValidator(_global_name)]
#: splits a recording may be given; None: assigned per recording, stratified and seeded (train/validation/test)
RecordingSplit = Literal["train", "validation", "test"] | None
TrainingSplit = Literal["train", "validation", "test", "all"]


@schema.section
@dataclass
class RosSection:
    """Names and timeouts of the ROS side (see ``config/console.yaml``; times in seconds)."""

    recognizer_node: GlobalName = "/recognizer"
    controller_node: GlobalName = "/icub_controller"
    joint_states_topic: GlobalName = "/joint_states"
    diagnostics_topic: GlobalName = "/diagnostics"
    node_name: Name = "operator_console"
    service_timeout: Seconds = 2.0
    load_model_timeout: Seconds = 20.0
    health_period: Seconds = 1.0
    health_timeout: Seconds = 0.5

    def recognizer(self, name: str) -> str:
        """Resolved name of the recognizer's private topic / service ``name`` (e.g. ``/recognizer/signals``)."""
        return f"{self.recognizer_node.rstrip('/')}/{name}"

    def controller(self, name: str) -> str:
        """Resolved name of the controller's private topic / service ``name`` (e.g. ``/icub_controller/arm``)."""
        return f"{self.controller_node.rstrip('/')}/{name}"


@schema.section
@dataclass
class DisplaySection:
    """Redraw rate (Hz), measurement windows (s), sizes."""

    refresh_rate: Hz = 30.0
    panel_rate: Hz = 10.0
    rate_window: Seconds = 2.0
    stale_after: Seconds = 1.0
    diagnostics_timeout: Seconds = 3.0
    log_lines: Annotated[int, Field(gt=0, le=1_000_000)] = 2000
    expected_rate: Hz = 30.0
    max_joints: Annotated[int, Field(gt=0, le=1000)] = 24


@schema.section
@dataclass
class EpisodeSection:
    """Fallbacks for the recognizer's segmentation parameters (s)."""

    rest_duration: Seconds = ep.REST_DURATION_S
    max_episode_duration: Seconds = ep.MAX_EPISODE_DURATION_S


@schema.section
@dataclass
class RecordingParameters:
    """How a demonstration is cut from the stream (units: s, m/s): shared by the ``recording`` section of
    ``config/console.yaml`` and the recorder's settings. ``split`` None: each new recording is assigned
    train/validation/test, stratified by (behaviour, object) and seeded (``split_seed``, ``split_fractions``)."""

    split: RecordingSplit = None
    split_fractions: tuple[
        Annotated[float, Field(ge=0, le=1)], Annotated[float, Field(ge=0, le=1)], Annotated[float, Field(ge=0, le=1)]
    ] = (0.6, 0.2, 0.2)
    split_seed: Annotated[int, Field(ge=0)] = 0
    speed_threshold: Annotated[float, Field(gt=0, le=10)] = DEFAULT_SPEED_THRESHOLD
    confirm_frames: Annotated[int, Field(gt=0, le=1000)] = ep.CONFIRM_FRAMES
    rest_duration: Seconds = ep.REST_DURATION_S
    velocity_window: Annotated[int, Field(ge=2, le=1000)] = VELOCITY_WINDOW_FRAMES
    pre_roll: NonNegSeconds = 1.0
    post_roll: NonNegSeconds = 0.3
    pad: NonNegSeconds = 0.5
    min_motion: NonNegSeconds = 0.3
    wait_timeout: Seconds = 60.0
    max_motion: Seconds = 10.0
    no_frames_timeout: Seconds = 2.0
    keep_raw_log: bool = True


@schema.section
@dataclass
class RecordingSection(RecordingParameters):
    """Recording of demonstrations from the LCM marker stream (see ``config/console.yaml``)."""

    folder: Name = "build/recordings/console"
    vz4000_config: Name = "config/vz4000.yaml"
    lcm_url: Name | None = None
    channel: Name | None = None
    wrist: Name | None = None
    objects: list[Name] | None = None
    behaviours: list[Name] = field(default_factory=lambda: ["R", "D", "L"])
    #: demonstrations recommended per behaviour and object: the top of docs/lab_setup.md's 15-20 (the learning
    #: curve there is flat from 4 on; the margin is for a real actor's variability)
    min_per_class: Annotated[int, Field(gt=0, le=100_000)] = 20


@schema.section
@dataclass
class TrainingSection:
    """Retraining from the trial folder: a deployed model folder or the library alone (hyper-parameters of
    :class:`~dmp_recognition.dmp.library.BehaviourLibrary`)."""

    models_folder: Name = "build/models/console"
    split: TrainingSplit = "train"
    max_epochs: Annotated[int, Field(gt=0, le=10_000_000)] = 3000
    rollout_epochs: Annotated[int, Field(ge=0, le=10_000_000)] = 0
    hidden: Annotated[list[Annotated[int, Field(gt=0, le=100_000)]], Field(min_length=1)] = field(
        default_factory=lambda: [32, 32]
    )
    seed: int = 0
    switch: bool = True
    #: write a deployed model folder (as ``train --data --out``: configuration chosen on validation); false, or too
    #: few demonstrations to hold out a validation split: the behaviour library alone (paper mode)
    deploy: bool = True
    #: epochs of the deployed folder's fine-tuned and multi-step libraries (None: ``train``'s defaults,
    #: :class:`~dmp_recognition.recognition.deployment.DeploySettings`)
    finetune_epochs: Annotated[int, Field(ge=0, le=10_000_000)] | None = None
    multistep_epochs: Annotated[int, Field(ge=0, le=10_000_000)] | None = None
    #: members per behaviour of the deployed folder's libraries (``train --ensemble``; 1: no ensemble)
    ensemble: Annotated[int, Field(ge=1, le=16)] = 1


@schema.section
@dataclass
class ConsoleConfig:
    """Complete console configuration (``source_path``: the file it was read from, not a YAML key)."""

    ros: RosSection = field(default_factory=RosSection)
    display: DisplaySection = field(default_factory=DisplaySection)
    episodes: EpisodeSection = field(default_factory=EpisodeSection)
    recording: RecordingSection = field(default_factory=RecordingSection)
    training: TrainingSection = field(default_factory=TrainingSection)
    source_path: str | None = None


def config_from_dict(data: dict | None, source_path: str | None = None) -> ConsoleConfig:
    """Validated :class:`ConsoleConfig` from a mapping shaped like ``config/console.yaml``.

    Raises
    ------
    ConsoleConfigError
        Unknown section or key, wrong type, value out of range (one line naming the key).
    """
    if isinstance(data, dict) and "source_path" in data:
        raise ConsoleConfigError("source_path", "unknown key (a typo? see the documented keys of this section)")
    try:
        cfg = schema.validate(ConsoleConfig, data)
    except schema.ConfigError as exc:
        raise ConsoleConfigError(exc.key, exc.reason) from None
    if cfg.ros.health_timeout >= cfg.ros.health_period:
        raise ConsoleConfigError(
            "ros.health_timeout",
            f"must be shorter than ros.health_period ({cfg.ros.health_period:g} s; got {cfg.ros.health_timeout:g} s)",
        )
    if abs(sum(cfg.recording.split_fractions) - 1.0) > 1e-6:
        raise ConsoleConfigError(
            "recording.split_fractions", f"must sum to 1 (got {list(cfg.recording.split_fractions)})"
        )
    cfg.source_path = source_path
    return cfg


def merge(base: dict, overrides: dict) -> dict:
    """Recursive dict merge (``overrides`` wins); returns a new dict (:func:`dmp_recognition.schema.merge`)."""
    return schema.merge(base, overrides)


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> ConsoleConfig:
    """Load ``path`` (default :func:`default_config_path`), apply ``overrides`` (same nesting) and validate.

    Raises
    ------
    ConsoleConfigError
        File unreadable, invalid YAML, unknown key, bad value (the message names the file and the key).
    """
    path = Path(path) if path is not None else default_config_path()
    try:
        data = schema.load_yaml(path)
    except schema.ConfigError as exc:
        raise ConsoleConfigError(exc.key, exc.reason) from None
    try:
        return config_from_dict(schema.merge(data, overrides or {}), source_path=str(path))
    except ConsoleConfigError as exc:
        raise ConsoleConfigError(f"{path}: {exc.key}", exc.reason) from None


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
            raise ConsoleConfigError("recording.vz4000_config", str(exc)) from exc
        url = url if url is not None else drv.lcm.url
        channel = channel or drv.lcm.frames_channel
        if wrist is None:
            try:
                wrist = drv.wrist.name
            except ConfigError as exc:
                raise ConsoleConfigError("recording.vz4000_config", str(exc)) from exc
        if objects is None:
            objects = [m.name for m in drv.marker("object")]
    if not objects:
        raise ConsoleConfigError(
            "recording.objects",
            "no object markers (set recording.objects or give markers with role object in the VZ4000 configuration)",
        )
    assert channel is not None and wrist is not None  # need_driver filled both in
    return RecordingSource(lcm_url=url or None, channel=channel, wrist=wrist, objects=list(objects))
