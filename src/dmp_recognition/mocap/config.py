"""Configuration of the VZ4000 driver and simulator: YAML file (``config/vz4000.yaml``) -> :class:`DriverConfig`.

Every section and key is documented in ``config/vz4000.yaml``; unknown keys are errors (typos must not be
silently ignored). Distances are metres unless the key says otherwise (``*_mm``), times seconds, rates Hz.

The calibration is the rigid transform from the tracker's frame (after the unit conversion to metres) to the
world frame, ``p_world = R p_device + t``, given as one of ``matrix`` (4x4), ``rotation_matrix`` (3x3),
``quaternion_xyzw`` or ``rotation_rpy_deg`` (extrinsic x-y-z angles in degrees, i.e. ``Rz(yaw) Ry(pitch)
Rx(roll)``), plus ``translation_m``.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import yaml

from dmp_recognition.mocap.errors import ConfigError
from dmp_recognition.mocap.framing import (
    ASTROBEE_MAX_MARKERS,
    DEFAULT_MAX_ABS_MM,
    DEFAULT_MAX_LINE_BYTES,
    EXTRA_TOKEN_MODES,
    MAX_ID,
    AsciiLineFraming,
    AstrobeeFraming,
)

DEFAULT_FRAMES_CHANNEL = "VZ4000_FRAMES"
DEFAULT_STATUS_CHANNEL = "VZ4000_STATUS"
DEFAULT_SIM_EVENTS_CHANNEL = "VZ4000_SIM_TRIALS"
TRANSPORT_KINDS = ("udp", "tcp", "serial")
FRAMING_KINDS = ("astrobee", "ascii")
MARKER_ROLES = ("wrist", "object", "marker")
PYSERIAL_URL_SCHEMES = ("socket", "loop", "rfc2217", "spy", "hwgrep", "alt", "cp2110")
ROTATION_TOLERANCE = 1e-6


def default_config_path() -> Path:
    """``config/vz4000.yaml`` of the package (source tree or catkin devel space)."""
    return Path(__file__).resolve().parents[3] / "config" / "vz4000.yaml"


# ---------------------------------------------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------------------------------------------
@dataclass
class ReconnectConfig:
    """Capped exponential back-off between reconnection attempts (s): initial_s * factor^k, at most max_s."""

    initial_s: float = 0.05
    max_s: float = 0.5
    factor: float = 2.0


@dataclass
class TransportConfig:
    """Where the frames come from.

    ``kind`` is ``"udp"`` (listen on ``udp_host:udp_port``), ``"tcp"`` (connect to ``tcp_host:tcp_port``) or
    ``"serial"`` (``serial_port`` is a device path or a pyserial URL such as ``socket://host:port`` or
    ``loop://``; ``baudrate`` in bit/s).
    """

    kind: str = "udp"
    udp_host: str = "0.0.0.0"
    udp_port: int = 9090
    recv_buffer_bytes: int = 1 << 20
    tcp_host: str = "127.0.0.1"
    tcp_port: int = 12345
    connect_timeout_s: float = 1.0
    idle_reconnect_s: float | None = 5.0
    serial_port: str = "/dev/ttyUSB0"
    baudrate: int = 115200
    poll_interval_s: float = 0.001
    serial_reader: str = "process"
    serial_reader_nice: int = -10
    read_timeout_s: float = 0.05
    max_read_bytes: int = 65536
    buffer_bytes: int = 4 << 20
    reconnect: ReconnectConfig = field(default_factory=ReconnectConfig)

    def describe(self) -> str:
        """Human-readable URL of the source."""
        if self.kind == "udp":
            return f"udp://{self.udp_host}:{self.udp_port}"
        if self.kind == "tcp":
            return f"tcp://{self.tcp_host}:{self.tcp_port}"
        return f"serial:{self.serial_port}@{self.baudrate}"


@dataclass
class FramingConfig:
    """Which framing the source speaks and its options (see :mod:`dmp_recognition.mocap.framing`)."""

    kind: str = "astrobee"
    max_abs_mm: float = DEFAULT_MAX_ABS_MM
    byte_order: str = "little"
    max_markers: int = ASTROBEE_MAX_MARKERS
    extra_token: str = "time_leading"
    channel_tcm: int = 1
    max_line_bytes: int = DEFAULT_MAX_LINE_BYTES
    time_scale_s: float = 1.0
    time_wrap_period: float | None = None

    @property
    def carries_tracker_time(self) -> bool:
        """True when frames carry the tracker's own time (ASCII time token), which a relay re-poll repeats.

        The Astrobee relay stamps each datagram with its own poll time instead, so there only the coordinates
        tell a re-poll from a new tracker frame.
        """
        return self.kind == "ascii" and self.extra_token.startswith("time")

    def make(self):
        """A fresh parser object for this framing."""
        if self.kind == "astrobee":
            return AstrobeeFraming(byte_order=self.byte_order, max_markers=self.max_markers,
                                   max_abs_mm=self.max_abs_mm)
        return AsciiLineFraming(extra_token=self.extra_token, channel_tcm=self.channel_tcm,
                                max_line_bytes=self.max_line_bytes, max_markers=self.max_markers,
                                max_abs_mm=self.max_abs_mm)


@dataclass
class MarkerSpec:
    """A configured marker: its (TCM, LED) identity, its name and its role (wrist, object centre, other)."""

    name: str
    tcm: int
    led: int
    role: str = "marker"

    @property
    def key(self) -> tuple:
        """(tcm, led) pair."""
        return (self.tcm, self.led)


@dataclass
class Calibration:
    """Rigid transform world <- device (metres), ``matrix`` of shape (4, 4); ``frame_id`` names the world frame."""

    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame_id: str = "world"

    @property
    def rotation(self) -> np.ndarray:
        """R, shape (3, 3)."""
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        """t, shape (3,), metres."""
        return self.matrix[:3, 3]

    def to_world(self, p_device_m: np.ndarray) -> np.ndarray:
        """World positions (m) of device positions ``p_device_m`` (m), shape (N, 3)."""
        return p_device_m @ self.rotation.T + self.translation

    def to_device(self, p_world_m: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_world`: device positions (m) of world positions (m), shape (N, 3)."""
        return (np.asarray(p_world_m, dtype=float) - self.translation) @ self.rotation


@dataclass
class HygieneConfig:
    """Frame hygiene (see :mod:`dmp_recognition.mocap.processing`).

    ``drop_repeats``: do not republish a device frame identical to the last published one.
    ``half_updated``: ``"drop"`` half-updated frames or ``"off"`` (publish them).
    ``zero_is_invisible``: a coordinate exactly 0 means not visible.
    ``jump_gate``: reject a marker position farther than ``max_speed_m_s * dt + jump_margin_m`` from its last
    accepted position; after ``max_consecutive_rejects`` rejections in a row the new position is accepted.
    """

    drop_repeats: bool = True
    half_updated: str = "drop"
    zero_is_invisible: bool = True
    jump_gate: bool = True
    max_speed_m_s: float = 5.0
    jump_margin_m: float = 0.02
    max_consecutive_rejects: int = 5
    time_gate: bool = True
    time_max_jump_s: float = 5.0
    time_confirm_frames: int = 3


@dataclass
class LcmConfig:
    """LCM URL (None: LCM's default, i.e. ``$LCM_DEFAULT_URL`` or its built-in multicast group) and channels."""

    url: str | None = None
    frames_channel: str = DEFAULT_FRAMES_CHANNEL
    status_channel: str = DEFAULT_STATUS_CHANNEL
    sim_events_channel: str = DEFAULT_SIM_EVENTS_CHANNEL
    status_rate_hz: float = 1.0


@dataclass
class DriverConfig:
    """Complete driver configuration."""

    transport: TransportConfig = field(default_factory=TransportConfig)
    framing: FramingConfig = field(default_factory=FramingConfig)
    expected_rate_hz: float = 30.0
    scale_to_m: float = 0.001
    markers: list = field(default_factory=list)
    publish_unconfigured: bool = False
    calibration: Calibration = field(default_factory=Calibration)
    hygiene: HygieneConfig = field(default_factory=HygieneConfig)
    lcm: LcmConfig = field(default_factory=LcmConfig)
    stdout_interval_s: float = 5.0
    source_path: str | None = None

    def marker(self, role: str) -> list:
        """Configured markers with ``role``."""
        return [m for m in self.markers if m.role == role]

    def marker_by_name(self, name: str) -> MarkerSpec:
        """The configured marker called ``name``; raises :class:`ConfigError` if there is none."""
        for m in self.markers:
            if m.name == name:
                return m
        raise ConfigError(f"no marker named {name!r} in the configuration (have {[m.name for m in self.markers]})")

    @property
    def wrist(self) -> MarkerSpec:
        """The marker with role ``wrist``; raises :class:`ConfigError` if none is configured."""
        wrists = self.marker("wrist")
        if not wrists:
            raise ConfigError("no marker with role 'wrist' in the configuration")
        return wrists[0]

    def copy(self) -> DriverConfig:
        """Deep copy (to change a few fields in a test or a tool)."""
        return copy.deepcopy(self)


# ---------------------------------------------------------------------------------------------------------------
# parsing helpers
# ---------------------------------------------------------------------------------------------------------------
def _section(d, where: str, allowed: tuple) -> dict:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(d).__name__}")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return d


def _num(d: dict, key: str, default, where: str, *, positive=False, nonneg=False, allow_none=False,
         integer=False):
    v = d.get(key, default)
    if v is None:
        if allow_none:
            return None
        raise ConfigError(f"{where}.{key} must be a number, got null")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}.{key} must be a number, got {v!r}")
    if integer and int(v) != v:
        raise ConfigError(f"{where}.{key} must be an integer, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{where}.{key} must be finite, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(f"{where}.{key} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ConfigError(f"{where}.{key} must be >= 0, got {v!r}")
    return int(v) if integer else float(v)


def _str(d: dict, key: str, default, where: str, choices=None, allow_none=False):
    v = d.get(key, default)
    if v is None and allow_none:
        return None
    if not isinstance(v, str):
        raise ConfigError(f"{where}.{key} must be a string, got {v!r}")
    if choices is not None and v not in choices:
        raise ConfigError(f"{where}.{key} must be one of {list(choices)}, got {v!r}")
    return v


def _bool(d: dict, key: str, default, where: str) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise ConfigError(f"{where}.{key} must be true or false, got {v!r}")
    return v


def _vector(v, n: int, where: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where} must be a list of {n} numbers, got {v!r}") from None
    if a.shape != (n,) or not np.isfinite(a).all():
        raise ConfigError(f"{where} must be a list of {n} finite numbers, got {v!r}")
    return a


def _matrix(v, shape: tuple, where: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where} must be a {shape[0]}x{shape[1]} list of lists, got {v!r}") from None
    if a.shape != shape or not np.isfinite(a).all():
        raise ConfigError(f"{where} must be a {shape[0]}x{shape[1]} matrix of finite numbers, got shape {a.shape}")
    return a


def _check_rotation(R: np.ndarray, where: str) -> np.ndarray:
    if np.abs(R @ R.T - np.eye(3)).max() > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1.0) > ROTATION_TOLERANCE:
        raise ConfigError(f"{where} is not a rotation (orthonormal with determinant +1 within {ROTATION_TOLERANCE})")
    return R


def parse_calibration(d) -> Calibration:
    """:class:`Calibration` from the ``calibration`` section (see the module docstring for the forms)."""
    where = "calibration"
    d = _section(d, where, ("frame_id", "matrix", "rotation_matrix", "quaternion_xyzw", "rotation_rpy_deg",
                            "translation_m"))
    frame_id = _str(d, "frame_id", "world", where)
    forms = [k for k in ("matrix", "rotation_matrix", "quaternion_xyzw", "rotation_rpy_deg") if k in d]
    if len(forms) > 1:
        raise ConfigError(f"{where}: give only one of matrix / rotation_matrix / quaternion_xyzw / "
                          f"rotation_rpy_deg (got {forms})")
    M = np.eye(4)
    if forms == ["matrix"]:
        if "translation_m" in d:
            raise ConfigError(f"{where}: matrix already holds the translation; remove translation_m")
        M = _matrix(d["matrix"], (4, 4), f"{where}.matrix")
        if np.abs(M[3] - [0, 0, 0, 1]).max() > ROTATION_TOLERANCE:
            raise ConfigError(f"{where}.matrix: last row must be [0, 0, 0, 1]")
        _check_rotation(M[:3, :3], f"{where}.matrix[:3, :3]")
        M[3] = [0, 0, 0, 1]
    else:
        from scipy.spatial.transform import Rotation

        if forms == ["rotation_matrix"]:
            R = _check_rotation(_matrix(d["rotation_matrix"], (3, 3), f"{where}.rotation_matrix"),
                                f"{where}.rotation_matrix")
        elif forms == ["quaternion_xyzw"]:
            q = _vector(d["quaternion_xyzw"], 4, f"{where}.quaternion_xyzw")
            if abs(np.linalg.norm(q) - 1.0) > 1e-3:
                raise ConfigError(f"{where}.quaternion_xyzw must have unit norm, got norm {np.linalg.norm(q):.6g}")
            R = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        elif forms == ["rotation_rpy_deg"]:
            R = Rotation.from_euler("xyz", _vector(d["rotation_rpy_deg"], 3, f"{where}.rotation_rpy_deg"),
                                    degrees=True).as_matrix()
        else:
            R = np.eye(3)
        M[:3, :3] = R
        if "translation_m" in d:
            M[:3, 3] = _vector(d["translation_m"], 3, f"{where}.translation_m")
    return Calibration(matrix=M, frame_id=frame_id)


def parse_markers(items) -> list:
    """List of :class:`MarkerSpec` from the ``markers`` section; names and (tcm, led) pairs must be unique."""
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConfigError("markers: expected a list of {name, tcm, led, role}")
    out = []
    for k, item in enumerate(items):
        where = f"markers[{k}]"
        item = _section(item, where, ("name", "tcm", "led", "role"))
        for key in ("name", "tcm", "led"):
            if key not in item:
                raise ConfigError(f"{where}: missing {key!r}")
        name = _str(item, "name", None, where)
        if not name or any(c.isspace() for c in name):
            raise ConfigError(f"{where}.name must be a non-empty name without spaces, got {name!r}")
        tcm = _num(item, "tcm", None, where, integer=True, nonneg=True)
        led = _num(item, "led", None, where, integer=True, nonneg=True)
        if tcm > MAX_ID or led > MAX_ID:
            raise ConfigError(f"{where}: tcm and led must be <= {MAX_ID}")
        out.append(MarkerSpec(name=name, tcm=tcm, led=led, role=_str(item, "role", "marker", where, MARKER_ROLES)))
    names = [m.name for m in out]
    keys = [m.key for m in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"markers: duplicate names in {names}")
    if len(set(keys)) != len(keys):
        raise ConfigError(f"markers: duplicate (tcm, led) pairs in {keys}")
    if len([m for m in out if m.role == "wrist"]) > 1:
        raise ConfigError("markers: more than one marker has role 'wrist'")
    return out


def config_from_dict(d: dict | None, source_path: str | None = None) -> DriverConfig:
    """Validate a configuration mapping (the parsed YAML) and build :class:`DriverConfig`."""
    d = _section(d or {}, "config", ("transport", "framing", "expected_rate_hz", "units", "markers",
                                      "publish_unconfigured", "calibration", "hygiene", "lcm", "status"))
    # transport
    t = _section(d.get("transport"), "transport", ("kind", "udp", "tcp", "serial", "read_timeout_s", "reconnect",
                                                    "max_read_bytes", "buffer_bytes"))
    tc = TransportConfig()
    tc.kind = _str(t, "kind", tc.kind, "transport", TRANSPORT_KINDS)
    tc.read_timeout_s = _num(t, "read_timeout_s", tc.read_timeout_s, "transport", positive=True)
    tc.max_read_bytes = _num(t, "max_read_bytes", tc.max_read_bytes, "transport", positive=True, integer=True)
    tc.buffer_bytes = _num(t, "buffer_bytes", tc.buffer_bytes, "transport", positive=True, integer=True)
    u = _section(t.get("udp"), "transport.udp", ("host", "port", "recv_buffer_bytes"))
    tc.udp_host = _str(u, "host", tc.udp_host, "transport.udp")
    tc.udp_port = _num(u, "port", tc.udp_port, "transport.udp", nonneg=True, integer=True)
    tc.recv_buffer_bytes = _num(u, "recv_buffer_bytes", tc.recv_buffer_bytes, "transport.udp", positive=True,
                                integer=True)
    c = _section(t.get("tcp"), "transport.tcp", ("host", "port", "connect_timeout_s", "idle_reconnect_s"))
    tc.tcp_host = _str(c, "host", tc.tcp_host, "transport.tcp")
    tc.tcp_port = _num(c, "port", tc.tcp_port, "transport.tcp", positive=True, integer=True)
    tc.connect_timeout_s = _num(c, "connect_timeout_s", tc.connect_timeout_s, "transport.tcp", positive=True)
    tc.idle_reconnect_s = _num(c, "idle_reconnect_s", tc.idle_reconnect_s, "transport.tcp", positive=True,
                               allow_none=True)
    s = _section(t.get("serial"), "transport.serial", ("port", "baudrate", "poll_interval_s", "reader",
                                                                 "reader_nice"))
    tc.serial_reader = _str(s, "reader", tc.serial_reader, "transport.serial", ("process", "inline"))
    tc.serial_reader_nice = _num(s, "reader_nice", tc.serial_reader_nice, "transport.serial", integer=True)
    tc.serial_port = _str(s, "port", tc.serial_port, "transport.serial")
    tc.baudrate = _num(s, "baudrate", tc.baudrate, "transport.serial", positive=True, integer=True)
    tc.poll_interval_s = _num(s, "poll_interval_s", tc.poll_interval_s, "transport.serial", positive=True)
    r = _section(t.get("reconnect"), "transport.reconnect", ("initial_s", "max_s", "factor"))
    rc = ReconnectConfig()
    rc.initial_s = _num(r, "initial_s", rc.initial_s, "transport.reconnect", positive=True)
    rc.max_s = _num(r, "max_s", rc.max_s, "transport.reconnect", positive=True)
    rc.factor = _num(r, "factor", rc.factor, "transport.reconnect", positive=True)
    if rc.max_s < rc.initial_s or rc.factor < 1.0:
        raise ConfigError("transport.reconnect: need max_s >= initial_s and factor >= 1")
    tc.reconnect = rc
    # framing
    f = _section(d.get("framing"), "framing", ("kind", "max_abs_mm", "astrobee", "ascii", "device_time"))
    fc = FramingConfig()
    fc.kind = _str(f, "kind", fc.kind, "framing", FRAMING_KINDS)
    fc.max_abs_mm = _num(f, "max_abs_mm", fc.max_abs_mm, "framing", positive=True)
    a = _section(f.get("astrobee"), "framing.astrobee", ("byte_order", "max_markers"))
    fc.byte_order = _str(a, "byte_order", fc.byte_order, "framing.astrobee", ("little", "big"))
    fc.max_markers = _num(a, "max_markers", fc.max_markers, "framing.astrobee", positive=True, integer=True)
    if fc.max_markers > ASTROBEE_MAX_MARKERS:
        raise ConfigError(f"framing.astrobee.max_markers must be <= {ASTROBEE_MAX_MARKERS}")
    s = _section(f.get("ascii"), "framing.ascii", ("extra_token", "channel_tcm", "max_line_bytes"))
    fc.extra_token = _str(s, "extra_token", fc.extra_token, "framing.ascii", EXTRA_TOKEN_MODES)
    fc.channel_tcm = _num(s, "channel_tcm", fc.channel_tcm, "framing.ascii", nonneg=True, integer=True)
    fc.max_line_bytes = _num(s, "max_line_bytes", fc.max_line_bytes, "framing.ascii", positive=True, integer=True)
    if fc.max_line_bytes < 16:
        raise ConfigError("framing.ascii.max_line_bytes must be at least 16")
    dt = _section(f.get("device_time"), "framing.device_time", ("scale_s", "wrap_period"))
    fc.time_scale_s = _num(dt, "scale_s", fc.time_scale_s, "framing.device_time", positive=True)
    fc.time_wrap_period = _num(dt, "wrap_period", fc.time_wrap_period, "framing.device_time", positive=True,
                               allow_none=True)
    if fc.kind == "astrobee" and tc.kind != "udp":
        raise ConfigError(f"framing astrobee needs datagrams: use transport kind 'udp' (got {tc.kind!r})")
    cfg = DriverConfig(transport=tc, framing=fc, source_path=source_path)
    cfg.expected_rate_hz = _num(d, "expected_rate_hz", cfg.expected_rate_hz, "config", positive=True)
    units = _section(d.get("units"), "units", ("scale_to_m",))
    cfg.scale_to_m = _num(units, "scale_to_m", cfg.scale_to_m, "units", positive=True)
    cfg.markers = parse_markers(d.get("markers"))
    cfg.publish_unconfigured = _bool(d, "publish_unconfigured", cfg.publish_unconfigured, "config")
    cfg.calibration = parse_calibration(d.get("calibration"))
    h = _section(d.get("hygiene"), "hygiene", ("drop_repeats", "half_updated", "zero_is_invisible", "jump_gate",
                                               "time_gate"))
    hc = HygieneConfig()
    hc.drop_repeats = _bool(h, "drop_repeats", hc.drop_repeats, "hygiene")
    hc.half_updated = _str(h, "half_updated", hc.half_updated, "hygiene", ("drop", "off"))
    hc.zero_is_invisible = _bool(h, "zero_is_invisible", hc.zero_is_invisible, "hygiene")
    j = _section(h.get("jump_gate"), "hygiene.jump_gate", ("enabled", "max_speed_m_s", "margin_m",
                                                            "max_consecutive_rejects"))
    hc.jump_gate = _bool(j, "enabled", hc.jump_gate, "hygiene.jump_gate")
    hc.max_speed_m_s = _num(j, "max_speed_m_s", hc.max_speed_m_s, "hygiene.jump_gate", positive=True)
    hc.jump_margin_m = _num(j, "margin_m", hc.jump_margin_m, "hygiene.jump_gate", nonneg=True)
    hc.max_consecutive_rejects = _num(j, "max_consecutive_rejects", hc.max_consecutive_rejects,
                                      "hygiene.jump_gate", nonneg=True, integer=True)
    tg = _section(h.get("time_gate"), "hygiene.time_gate", ("enabled", "max_jump_s", "confirm_frames"))
    hc.time_gate = _bool(tg, "enabled", hc.time_gate, "hygiene.time_gate")
    hc.time_max_jump_s = _num(tg, "max_jump_s", hc.time_max_jump_s, "hygiene.time_gate", positive=True)
    hc.time_confirm_frames = _num(tg, "confirm_frames", hc.time_confirm_frames, "hygiene.time_gate",
                                  positive=True, integer=True)
    cfg.hygiene = hc
    lc = _section(d.get("lcm"), "lcm", ("url", "frames_channel", "status_channel", "sim_events_channel",
                                        "status_rate_hz"))
    cfg.lcm = LcmConfig(
        url=_str(lc, "url", None, "lcm", allow_none=True),
        frames_channel=_str(lc, "frames_channel", DEFAULT_FRAMES_CHANNEL, "lcm"),
        status_channel=_str(lc, "status_channel", DEFAULT_STATUS_CHANNEL, "lcm"),
        sim_events_channel=_str(lc, "sim_events_channel", DEFAULT_SIM_EVENTS_CHANNEL, "lcm"),
        status_rate_hz=_num(lc, "status_rate_hz", 1.0, "lcm", positive=True),
    )
    st = _section(d.get("status"), "status", ("stdout_interval_s",))
    cfg.stdout_interval_s = _num(st, "stdout_interval_s", cfg.stdout_interval_s, "status", nonneg=True)
    return cfg


def load_yaml(path: str | os.PathLike) -> dict:
    """Parsed YAML mapping of ``path``; raises :class:`ConfigError` with the file name on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read configuration {path}: {exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from exc
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data or {}


def merge(base: dict, overrides: dict) -> dict:
    """Recursive dict merge (``overrides`` wins); returns a new dict."""
    out = copy.deepcopy(base)
    for k, v in (overrides or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_config(path: str | os.PathLike | None = None, overrides: dict | None = None) -> DriverConfig:
    """Load ``path`` (default :func:`default_config_path`), apply ``overrides`` (same nesting) and validate.

    Raises
    ------
    ConfigError
        File unreadable, invalid YAML, unknown key, bad value.
    """
    path = Path(path) if path is not None else default_config_path()
    try:
        return config_from_dict(merge(load_yaml(path), overrides or {}), source_path=str(path))
    except ConfigError as exc:
        if str(path) in str(exc):
            raise
        raise ConfigError(f"{path}: {exc}") from exc


def parse_source_url(url: str) -> dict:
    """Transport overrides from a source URL.

    ``udp://HOST:PORT`` (listen), ``tcp://HOST:PORT`` (connect), ``serial:///dev/ttyUSB0?baudrate=115200``
    or a bare ``/dev/...`` path, and pyserial URLs (``socket://HOST:PORT``, ``loop://``, ``rfc2217://...``)
    which are opened with ``serial.serial_for_url``. Returns a mapping for :func:`load_config` ``overrides``.
    """
    if not isinstance(url, str) or not url:
        raise ConfigError(f"source must be a URL string, got {url!r}")
    if url.startswith("/") or url.startswith("COM"):
        return {"transport": {"kind": "serial", "serial": {"port": url}}}
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme in ("udp", "tcp"):
        if parts.hostname is None or parts.port is None:
            raise ConfigError(f"source {url!r}: expected {scheme}://HOST:PORT")
        return {"transport": {"kind": scheme, scheme: {"host": parts.hostname, "port": parts.port}}}
    if scheme == "serial":
        port = parts.path or parts.netloc
        if not port:
            raise ConfigError(f"source {url!r}: expected serial:///dev/ttyXXX[?baudrate=N]")
        serial = {"port": port}
        q = parse_qs(parts.query)
        if "baudrate" in q:
            try:
                serial["baudrate"] = int(q["baudrate"][0])
            except ValueError:
                raise ConfigError(f"source {url!r}: baudrate must be an integer") from None
        return {"transport": {"kind": "serial", "serial": serial}}
    if scheme in PYSERIAL_URL_SCHEMES:
        return {"transport": {"kind": "serial", "serial": {"port": url}}}
    raise ConfigError(f"source {url!r}: unknown scheme; use udp://, tcp://, serial://, /dev/..., socket:// or loop://")
