"""Configuration of the VZ4000 driver and simulator: YAML file (``config/vz4000.yaml``) -> :class:`DriverConfig`.

The file's form is the schema below (:mod:`dmp_recognition.schema` sections: types, ranges and defaults in one
place); the YAML file carries only the lab's overrides (markers, calibration) and comments. Unknown keys, wrong
types (``'no'`` is not a bool), NaN/inf and values out of range are errors, one line naming the key;
``vz4000_driver --print-config`` prints the effective configuration. Distances are metres unless the key says
otherwise (``*_mm``), times seconds, rates Hz.

The calibration is the rigid transform from the tracker's frame (after the unit conversion to metres) to the
world frame, ``p_world = R p_device + t``, given as one of ``matrix`` (4x4), ``rotation_matrix`` (3x3),
``quaternion_xyzw`` or ``rotation_rpy_deg`` (extrinsic x-y-z angles in degrees, i.e. ``Rz(yaw) Ry(pitch)
Rx(roll)``), plus ``translation_m``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal
from urllib.parse import parse_qs, urlsplit

import numpy as np
from pydantic import Field

from dmp_recognition import schema
from dmp_recognition.mocap.errors import ConfigError
from dmp_recognition.mocap.framing import (
    ASTROBEE_MAX_MARKERS,
    DEFAULT_MAX_ABS_MM,
    DEFAULT_MAX_LINE_BYTES,
    MAX_ID,
    AsciiLineFraming,
    AstrobeeFraming,
)
from dmp_recognition.paths import config_dir

DEFAULT_FRAMES_CHANNEL = "VZ4000_FRAMES"
DEFAULT_STATUS_CHANNEL = "VZ4000_STATUS"
DEFAULT_SIM_EVENTS_CHANNEL = "VZ4000_SIM_TRIALS"
TRANSPORT_KINDS = ("udp", "tcp", "serial")
FRAMING_KINDS = ("astrobee", "ascii")
MARKER_ROLES = ("wrist", "object", "marker")
SERIAL_READERS = ("process", "inline")
PYSERIAL_URL_SCHEMES = ("socket", "loop", "rfc2217", "spy", "hwgrep", "alt", "cp2110")
ROTATION_TOLERANCE = 1e-6

Port = Annotated[int, Field(ge=0, le=65535)]
Seconds = Annotated[float, Field(gt=0, le=3600)]
Id = Annotated[int, Field(ge=0, le=MAX_ID)]
Channel = Annotated[str, Field(min_length=1, max_length=255, pattern=r"^\S+$")]


def default_config_path() -> Path:
    """``config/vz4000.yaml`` of the package (source tree, devel or install space)."""
    return config_dir() / "vz4000.yaml"


# ---------------------------------------------------------------------------------------------------------------
# the file's schema (defaults here, once)
# ---------------------------------------------------------------------------------------------------------------
@schema.section
@dataclass
class UdpSection:
    """``transport.udp``: listen on ``host:port`` (the Astrobee relay sends to port 9090)."""

    host: Annotated[str, Field(min_length=1)] = "0.0.0.0"
    port: Port = 9090
    recv_buffer_bytes: Annotated[int, Field(ge=4096, le=1 << 30)] = 1 << 20


@schema.section
@dataclass
class TcpSection:
    """``transport.tcp``: connect to the KU relay's server; a connection silent ``idle_reconnect_s`` is reopened."""

    host: Annotated[str, Field(min_length=1)] = "127.0.0.1"
    port: Annotated[int, Field(ge=1, le=65535)] = 12345
    connect_timeout_s: Annotated[float, Field(gt=0, le=60)] = 1.0
    idle_reconnect_s: Seconds | None = 5.0


@schema.section
@dataclass
class SerialSection:
    """``transport.serial``: a device path or a pyserial URL (``socket://``, ``loop://``), baud rate in bit/s.

    ``reader``: ``process`` (a reader process copies the device into a 1 MiB pipe at nice ``reader_nice`` where
    permitted) or ``inline`` (read in the driver process); ``poll_interval_s`` is for URL handlers without a
    file descriptor.
    """

    port: Annotated[str, Field(min_length=1)] = "/dev/ttyUSB0"
    baudrate: Annotated[int, Field(ge=50, le=20_000_000)] = 115200
    poll_interval_s: Annotated[float, Field(gt=0, le=1)] = 0.001
    reader: Literal["process", "inline"] = "process"
    reader_nice: Annotated[int, Field(ge=-20, le=19)] = -10


@schema.section
@dataclass
class ReconnectConfig:
    """Capped exponential back-off between reconnection attempts (s): initial_s * factor^k, at most max_s."""

    initial_s: Annotated[float, Field(gt=0, le=60)] = 0.02
    max_s: Annotated[float, Field(gt=0, le=600)] = 0.1
    factor: Annotated[float, Field(ge=1, le=10)] = 2.0


@schema.section
@dataclass
class TransportSection:
    """``transport``: where the frames come from (``kind``) and how they are read."""

    kind: Literal["udp", "tcp", "serial"] = "udp"
    udp: UdpSection = field(default_factory=UdpSection)
    tcp: TcpSection = field(default_factory=TcpSection)
    serial: SerialSection = field(default_factory=SerialSection)
    read_timeout_s: Annotated[float, Field(gt=0, le=5)] = 0.05
    max_read_bytes: Annotated[int, Field(ge=1024, le=16 << 20)] = 65536
    buffer_bytes: Annotated[int, Field(ge=65536, le=1 << 30)] = 4 << 20
    reconnect: ReconnectConfig = field(default_factory=ReconnectConfig)


@schema.section
@dataclass
class AstrobeeSection:
    """``framing.astrobee``: the relay's byte order (native: little-endian on x86) and marker limit."""

    byte_order: Literal["little", "big"] = "little"
    max_markers: Annotated[int, Field(ge=1, le=ASTROBEE_MAX_MARKERS)] = ASTROBEE_MAX_MARKERS


@schema.section
@dataclass
class AsciiSection:
    """``framing.ascii``: meaning of the extra token, TCM id of ``Channel<N>`` ids, longest line kept (bytes)."""

    extra_token: Literal["time_leading", "time_trailing", "ignore_leading", "ignore_trailing"] = "time_leading"
    channel_tcm: Id = 1
    max_line_bytes: Annotated[int, Field(ge=16, le=16 << 20)] = DEFAULT_MAX_LINE_BYTES


@schema.section
@dataclass
class DeviceTimeSection:
    """``framing.device_time``: seconds per raw unit, and the raw period of a wrapping counter (None: no wrap)."""

    scale_s: Annotated[float, Field(gt=0, le=1e6)] = 1.0
    wrap_period: Annotated[float, Field(gt=0, le=1e15)] | None = None


@schema.section
@dataclass
class FramingSection:
    """``framing``: what the source speaks; coordinates beyond ``max_abs_mm`` (mm) are corrupt data."""

    kind: Literal["astrobee", "ascii"] = "astrobee"
    max_abs_mm: Annotated[float, Field(gt=0, le=1e7)] = DEFAULT_MAX_ABS_MM
    astrobee: AstrobeeSection = field(default_factory=AstrobeeSection)
    ascii: AsciiSection = field(default_factory=AsciiSection)
    device_time: DeviceTimeSection = field(default_factory=DeviceTimeSection)


@schema.section
@dataclass
class UnitsSection:
    """``units``: metres per device unit (VZ4000: mm)."""

    scale_to_m: Annotated[float, Field(gt=0, le=1000)] = 0.001


@schema.section
@dataclass
class MarkerSection:
    """One entry of ``markers``: name (no spaces), (TCM, LED) identity and role."""

    name: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^\S+$")]
    tcm: Id
    led: Id
    role: Literal["wrist", "object", "marker"] = "marker"


@schema.section
@dataclass
class CalibrationSection:
    """``calibration``: world <- tracker; one rotation form (or none: identity) plus ``translation_m``."""

    frame_id: Annotated[str, Field(min_length=1)] = "world"
    matrix: list[list[float]] | None = None
    rotation_matrix: list[list[float]] | None = None
    quaternion_xyzw: tuple[float, float, float, float] | None = None
    rotation_rpy_deg: tuple[float, float, float] | None = None
    translation_m: tuple[float, float, float] | None = None


@schema.section
@dataclass
class JumpGateSection:
    """``hygiene.jump_gate``: a position farther than ``max_speed_m_s * dt + margin_m`` (m) is a reflection."""

    enabled: bool = True
    max_speed_m_s: Annotated[float, Field(gt=0, le=1000)] = 5.0
    margin_m: Annotated[float, Field(ge=0, le=10)] = 0.02
    max_consecutive_rejects: Annotated[int, Field(ge=0, le=10_000)] = 5


@schema.section
@dataclass
class TimeGateSection:
    """``hygiene.time_gate``: device clock ahead of the host's, or back, by more than ``max_jump_s`` is dropped."""

    enabled: bool = True
    max_jump_s: Annotated[float, Field(gt=0, le=1e6)] = 5.0
    confirm_frames: Annotated[int, Field(ge=1, le=1000)] = 3


@schema.section
@dataclass
class HygieneSection:
    """``hygiene``: repeats, half-updated frames, occlusion by zeros, the jump gate and the time gate."""

    drop_repeats: bool = True
    half_updated: Literal["drop", "off"] = "drop"
    zero_is_invisible: bool = True
    jump_gate: JumpGateSection = field(default_factory=JumpGateSection)
    time_gate: TimeGateSection = field(default_factory=TimeGateSection)


@schema.section
@dataclass
class LcmSection:
    """``lcm``: URL (None: LCM's default, ``$LCM_DEFAULT_URL``), channels, status rate (Hz)."""

    url: Annotated[str, Field(min_length=1)] | None = None
    frames_channel: Channel = DEFAULT_FRAMES_CHANNEL
    status_channel: Channel = DEFAULT_STATUS_CHANNEL
    sim_events_channel: Channel = DEFAULT_SIM_EVENTS_CHANNEL
    status_rate_hz: Annotated[float, Field(gt=0, le=100)] = 1.0


@schema.section
@dataclass
class StatusSection:
    """``status``: seconds between stdout status lines (0: none)."""

    stdout_interval_s: Annotated[float, Field(ge=0, le=86400)] = 5.0


@schema.section
@dataclass
class Vz4000File:
    """The whole ``vz4000.yaml``."""

    transport: TransportSection = field(default_factory=TransportSection)
    framing: FramingSection = field(default_factory=FramingSection)
    expected_rate_hz: Annotated[float, Field(gt=0, le=100_000)] = 30.0
    units: UnitsSection = field(default_factory=UnitsSection)
    markers: list[MarkerSection] = field(default_factory=list)
    publish_unconfigured: bool = False
    calibration: CalibrationSection = field(default_factory=CalibrationSection)
    hygiene: HygieneSection = field(default_factory=HygieneSection)
    lcm: LcmSection = field(default_factory=LcmSection)
    status: StatusSection = field(default_factory=StatusSection)


# ---------------------------------------------------------------------------------------------------------------
# the driver's runtime view (flat attributes; every default comes from the sections above)
# ---------------------------------------------------------------------------------------------------------------
_T, _U, _C, _S = TransportSection(), UdpSection(), TcpSection(), SerialSection()
_F, _A, _X, _D = FramingSection(), AstrobeeSection(), AsciiSection(), DeviceTimeSection()
_H, _J, _G, _L = HygieneSection(), JumpGateSection(), TimeGateSection(), LcmSection()


@dataclass
class TransportConfig:
    """Where the frames come from (see :class:`TransportSection`); ``kind`` udp / tcp / serial."""

    kind: str = _T.kind
    udp_host: str = _U.host
    udp_port: int = _U.port
    recv_buffer_bytes: int = _U.recv_buffer_bytes
    tcp_host: str = _C.host
    tcp_port: int = _C.port
    connect_timeout_s: float = _C.connect_timeout_s
    idle_reconnect_s: float | None = _C.idle_reconnect_s
    serial_port: str = _S.port
    baudrate: int = _S.baudrate
    poll_interval_s: float = _S.poll_interval_s
    serial_reader: str = _S.reader
    serial_reader_nice: int = _S.reader_nice
    read_timeout_s: float = _T.read_timeout_s
    max_read_bytes: int = _T.max_read_bytes
    buffer_bytes: int = _T.buffer_bytes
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

    kind: str = _F.kind
    max_abs_mm: float = _F.max_abs_mm
    byte_order: str = _A.byte_order
    max_markers: int = _A.max_markers
    extra_token: str = _X.extra_token
    channel_tcm: int = _X.channel_tcm
    max_line_bytes: int = _X.max_line_bytes
    time_scale_s: float = _D.scale_s
    time_wrap_period: float | None = _D.wrap_period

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
            return AstrobeeFraming(byte_order=self.byte_order, max_markers=self.max_markers, max_abs_mm=self.max_abs_mm)
        return AsciiLineFraming(
            extra_token=self.extra_token,
            channel_tcm=self.channel_tcm,
            max_line_bytes=self.max_line_bytes,
            max_markers=self.max_markers,
            max_abs_mm=self.max_abs_mm,
        )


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
    frame_id: str = CalibrationSection.frame_id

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
    """Frame hygiene (see :class:`HygieneSection` and :mod:`dmp_recognition.mocap.processing`)."""

    drop_repeats: bool = _H.drop_repeats
    half_updated: str = _H.half_updated
    zero_is_invisible: bool = _H.zero_is_invisible
    jump_gate: bool = _J.enabled
    max_speed_m_s: float = _J.max_speed_m_s
    jump_margin_m: float = _J.margin_m
    max_consecutive_rejects: int = _J.max_consecutive_rejects
    time_gate: bool = _G.enabled
    time_max_jump_s: float = _G.max_jump_s
    time_confirm_frames: int = _G.confirm_frames


@dataclass
class LcmConfig:
    """LCM URL (None: LCM's default, i.e. ``$LCM_DEFAULT_URL`` or its built-in multicast group) and channels."""

    url: str | None = _L.url
    frames_channel: str = _L.frames_channel
    status_channel: str = _L.status_channel
    sim_events_channel: str = _L.sim_events_channel
    status_rate_hz: float = _L.status_rate_hz


@dataclass
class DriverConfig:
    """Complete driver configuration (the runtime view of a validated :class:`Vz4000File`)."""

    transport: TransportConfig = field(default_factory=TransportConfig)
    framing: FramingConfig = field(default_factory=FramingConfig)
    expected_rate_hz: float = Vz4000File.expected_rate_hz
    scale_to_m: float = UnitsSection.scale_to_m
    markers: list = field(default_factory=list)
    publish_unconfigured: bool = Vz4000File.publish_unconfigured
    calibration: Calibration = field(default_factory=Calibration)
    hygiene: HygieneConfig = field(default_factory=HygieneConfig)
    lcm: LcmConfig = field(default_factory=LcmConfig)
    stdout_interval_s: float = StatusSection.stdout_interval_s
    source_path: str | None = None
    file: Vz4000File = field(default_factory=Vz4000File)

    def marker(self, role: str) -> list:
        """Configured markers with ``role``."""
        return [m for m in self.markers if m.role == role]

    def marker_by_name(self, name: str) -> MarkerSpec:
        """The configured marker called ``name``; raises :class:`ConfigError` if there is none."""
        for m in self.markers:
            if m.name == name:
                return m
        raise ConfigError("markers", f"no marker named {name!r} (have {[m.name for m in self.markers]})")

    @property
    def wrist(self) -> MarkerSpec:
        """The marker with role ``wrist``; raises :class:`ConfigError` if none is configured."""
        wrists = self.marker("wrist")
        if not wrists:
            raise ConfigError("markers", "no marker with role 'wrist'")
        return wrists[0]

    def copy(self) -> DriverConfig:
        """Deep copy (to change a few fields in a test or a tool)."""
        return copy.deepcopy(self)


# ---------------------------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------------------------
def _finite_array(v, shape: tuple, key: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != shape:
        raise ConfigError(key, f"must be a {'x'.join(map(str, shape))} list of numbers (got shape {a.shape})")
    return a


def _check_rotation(R: np.ndarray, key: str) -> np.ndarray:
    if np.abs(R @ R.T - np.eye(3)).max() > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1.0) > ROTATION_TOLERANCE:
        raise ConfigError(key, f"is not a rotation (orthonormal with determinant +1 within {ROTATION_TOLERANCE})")
    return R


def _rotation(c: CalibrationSection, form: str, where: str) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    if form == "rotation_matrix":
        key = f"{where}.rotation_matrix"
        return _check_rotation(_finite_array(c.rotation_matrix, (3, 3), key), key)
    if form == "quaternion_xyzw":
        q = np.asarray(c.quaternion_xyzw, dtype=float)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise ConfigError(f"{where}.quaternion_xyzw", f"must have unit norm (got norm {norm:.6g})")
        return Rotation.from_quat(q / norm).as_matrix()
    if form == "rotation_rpy_deg":
        return Rotation.from_euler("xyz", np.asarray(c.rotation_rpy_deg, dtype=float), degrees=True).as_matrix()
    return np.eye(3)


def calibration_from_section(c: CalibrationSection, where: str = "calibration") -> Calibration:
    """:class:`Calibration` of a validated section (one rotation form; see the module docstring)."""
    forms = [
        k for k in ("matrix", "rotation_matrix", "quaternion_xyzw", "rotation_rpy_deg") if getattr(c, k) is not None
    ]
    if len(forms) > 1:
        raise ConfigError(
            where, f"give only one of matrix / rotation_matrix / quaternion_xyzw / rotation_rpy_deg (got {forms})"
        )
    M = np.eye(4)
    if forms == ["matrix"]:
        if c.translation_m is not None:
            raise ConfigError(
                f"{where}.translation_m", "the matrix already holds the translation; remove translation_m"
            )
        M = _finite_array(c.matrix, (4, 4), f"{where}.matrix")
        if np.abs(M[3] - [0, 0, 0, 1]).max() > ROTATION_TOLERANCE:
            raise ConfigError(f"{where}.matrix", "last row must be [0, 0, 0, 1]")
        _check_rotation(M[:3, :3], f"{where}.matrix")
        M[3] = [0, 0, 0, 1]
    else:
        M[:3, :3] = _rotation(c, forms[0] if forms else "", where)
        if c.translation_m is not None:
            M[:3, 3] = c.translation_m
    return Calibration(matrix=M, frame_id=c.frame_id)


def parse_calibration(d) -> Calibration:
    """:class:`Calibration` from the ``calibration`` mapping (validated; see the module docstring)."""
    return calibration_from_section(_validate(CalibrationSection, d, "calibration"))


def markers_from_sections(items: list) -> list:
    """List of :class:`MarkerSpec`; names and (tcm, led) pairs must be unique, at most one wrist."""
    out = [MarkerSpec(name=m.name, tcm=m.tcm, led=m.led, role=m.role) for m in items]
    names = [m.name for m in out]
    keys = [m.key for m in out]
    if len(set(names)) != len(names):
        raise ConfigError("markers", f"duplicate names in {names}")
    if len(set(keys)) != len(keys):
        raise ConfigError("markers", f"duplicate (tcm, led) pairs in {keys}")
    if len([m for m in out if m.role == "wrist"]) > 1:
        raise ConfigError("markers", "more than one marker has role 'wrist'")
    return out


def _validate(cls, data, where: str):
    try:
        return schema.validate(cls, data, where=where)
    except schema.ConfigError as exc:
        raise ConfigError(exc.key, exc.reason) from None


def _transport(t: TransportSection) -> TransportConfig:
    r = t.reconnect
    if r.max_s < r.initial_s:
        raise ConfigError("transport.reconnect.max_s", f"must be >= initial_s ({r.initial_s:g}), got {r.max_s:g}")
    return TransportConfig(
        kind=t.kind,
        udp_host=t.udp.host,
        udp_port=t.udp.port,
        recv_buffer_bytes=t.udp.recv_buffer_bytes,
        tcp_host=t.tcp.host,
        tcp_port=t.tcp.port,
        connect_timeout_s=t.tcp.connect_timeout_s,
        idle_reconnect_s=t.tcp.idle_reconnect_s,
        serial_port=t.serial.port,
        baudrate=t.serial.baudrate,
        poll_interval_s=t.serial.poll_interval_s,
        serial_reader=t.serial.reader,
        serial_reader_nice=t.serial.reader_nice,
        read_timeout_s=t.read_timeout_s,
        max_read_bytes=t.max_read_bytes,
        buffer_bytes=t.buffer_bytes,
        reconnect=copy.copy(r),
    )


def _framing(f: FramingSection, transport_kind: str) -> FramingConfig:
    if f.kind == "astrobee" and transport_kind != "udp":
        raise ConfigError(
            "framing.kind",
            f"astrobee needs datagrams: use transport kind 'udp' (got {transport_kind!r}), or framing ascii",
        )
    return FramingConfig(
        kind=f.kind,
        max_abs_mm=f.max_abs_mm,
        byte_order=f.astrobee.byte_order,
        max_markers=f.astrobee.max_markers,
        extra_token=f.ascii.extra_token,
        channel_tcm=f.ascii.channel_tcm,
        max_line_bytes=f.ascii.max_line_bytes,
        time_scale_s=f.device_time.scale_s,
        time_wrap_period=f.device_time.wrap_period,
    )


def config_from_dict(d: dict | None, source_path: str | None = None) -> DriverConfig:
    """Validate a configuration mapping (the parsed YAML) and build :class:`DriverConfig`.

    Raises
    ------
    ConfigError
        One line naming the key (unknown key, wrong type, out of range, inconsistent values).
    """
    f = _validate(Vz4000File, d, "")
    h, j, g, lc = f.hygiene, f.hygiene.jump_gate, f.hygiene.time_gate, f.lcm
    tc = _transport(f.transport)
    return DriverConfig(
        transport=tc,
        framing=_framing(f.framing, tc.kind),
        expected_rate_hz=f.expected_rate_hz,
        scale_to_m=f.units.scale_to_m,
        markers=markers_from_sections(f.markers),
        publish_unconfigured=f.publish_unconfigured,
        calibration=calibration_from_section(f.calibration),
        hygiene=HygieneConfig(
            drop_repeats=h.drop_repeats,
            half_updated=h.half_updated,
            zero_is_invisible=h.zero_is_invisible,
            jump_gate=j.enabled,
            max_speed_m_s=j.max_speed_m_s,
            jump_margin_m=j.margin_m,
            max_consecutive_rejects=j.max_consecutive_rejects,
            time_gate=g.enabled,
            time_max_jump_s=g.max_jump_s,
            time_confirm_frames=g.confirm_frames,
        ),
        lcm=LcmConfig(
            url=lc.url,
            frames_channel=lc.frames_channel,
            status_channel=lc.status_channel,
            sim_events_channel=lc.sim_events_channel,
            status_rate_hz=lc.status_rate_hz,
        ),
        stdout_interval_s=f.status.stdout_interval_s,
        source_path=source_path,
        file=f,
    )


def load_config(path: str | os.PathLike | None = None, overrides: dict | None = None) -> DriverConfig:
    """Load ``path`` (default :func:`default_config_path`), apply ``overrides`` (same nesting) and validate.

    Raises
    ------
    ConfigError
        One line: the file and the key (file unreadable, invalid YAML, unknown key, bad value).
    """
    path = Path(path) if path is not None else default_config_path()
    try:
        data = schema.load_yaml(path)
    except schema.ConfigError as exc:
        raise ConfigError(exc.key, exc.reason) from None
    try:
        return config_from_dict(schema.merge(data, overrides or {}), source_path=str(path))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc.key}" if exc.key else str(path), exc.reason) from None


def _host_port(url: str, parts, scheme: str) -> tuple:
    try:
        port = parts.port
    except ValueError:  # urlsplit: "Port out of range 0-65535" or not a number
        port = -1
    host = parts.hostname
    if not host or port is None:
        raise ConfigError("--source", f"{url!r}: expected {scheme}://HOST:PORT")
    if not 1 <= port <= 65535:
        raise ConfigError("--source", f"{url!r}: port must be a number in 1..65535")
    if any(c.isspace() for c in host) or host.startswith("-"):
        raise ConfigError("--source", f"{url!r}: bad host {host!r}")
    return host, port


def parse_source_url(url: str) -> dict:
    """Transport overrides from a source URL.

    ``udp://HOST:PORT`` (listen), ``tcp://HOST:PORT`` (connect), ``serial:///dev/ttyUSB0?baudrate=115200``
    or a bare absolute device path, and pyserial URLs (``socket://HOST:PORT``, ``loop://``,
    ``rfc2217://...``) which are opened with ``serial.serial_for_url``. Returns a mapping for
    :func:`load_config` ``overrides``; a bad URL is a :class:`ConfigError` on key ``--source``.
    """
    if not isinstance(url, str) or not url.strip():
        raise ConfigError("--source", f"must be a URL, got {url!r}")
    if url.startswith("/") or url.startswith("COM"):
        return {"transport": {"kind": "serial", "serial": {"port": url}}}
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme in ("udp", "tcp"):
        host, port = _host_port(url, parts, scheme)
        return {"transport": {"kind": scheme, scheme: {"host": host, "port": port}}}
    if scheme == "serial":
        port = parts.path or parts.netloc
        if not port:
            raise ConfigError("--source", f"{url!r}: expected serial:///dev/ttyXXX[?baudrate=N]")
        serial: dict[str, str | int] = {"port": port}
        q = parse_qs(parts.query)
        if "baudrate" in q:
            try:
                serial["baudrate"] = int(q["baudrate"][0])
            except ValueError:
                raise ConfigError("--source", f"{url!r}: baudrate must be an integer") from None
        return {"transport": {"kind": "serial", "serial": serial}}
    if scheme in PYSERIAL_URL_SCHEMES:
        return {"transport": {"kind": "serial", "serial": {"port": url}}}
    raise ConfigError(
        "--source", f"{url!r}: unknown scheme; use udp://, tcp://, serial://, a device path, socket:// or loop://"
    )


# ---------------------------------------------------------------------------------------------------------------
# reference (docs/vz4000.md holds this table; a test keeps the two equal)
# ---------------------------------------------------------------------------------------------------------------
_BOUNDS = (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"), ("min_length", "length >="))


def _allowed(tp) -> str:
    import typing

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        inner = [a for a in args if a is not type(None)]
        return (_allowed(inner[0]) if len(inner) == 1 else " or ".join(map(_allowed, inner))) + " or null"
    if origin is Literal:
        return " \\| ".join(str(a) for a in args)
    if origin is tuple:
        return f"list of {len(args)} numbers"
    if origin is list:
        return "list of lists of numbers" if typing.get_origin(args[0]) is list else "list"
    if origin is typing.Annotated:
        base, meta = args[0], args[1:]
        parts = [
            f"{sym} {getattr(m, name):g}" if isinstance(getattr(m, name), float) else f"{sym} {getattr(m, name)}"
            for info in meta
            for m in getattr(info, "metadata", [])
            for name, sym in _BOUNDS
            if hasattr(m, name)
        ]
        return f"{base.__name__}" + (f" ({', '.join(parts)})" if parts else "")
    return getattr(tp, "__name__", str(tp)).replace("list[", "list of ")


def config_reference() -> str:
    """Markdown table of every key of ``vz4000.yaml``: key, default, allowed values (from the schema)."""
    import typing

    rows = ["| key | default | allowed |", "|---|---|---|"]

    def walk(cls, prefix: str) -> None:
        hints = typing.get_type_hints(cls, include_extras=True)
        for f in dataclasses.fields(cls):
            tp, key = hints[f.name], prefix + f.name
            if dataclasses.is_dataclass(tp):
                walk(tp, key + ".")
                continue
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                default = "(required)"
            shown = (
                "null"
                if default is None
                else ("[]" if default == [] else str(default).lower() if isinstance(default, bool) else default)
            )
            rows.append(f"| `{key}` | {shown} | {_allowed(tp)} |")

    walk(Vz4000File, "")
    walk(MarkerSection, "markers[].")
    return "\n".join(rows) + "\n"
