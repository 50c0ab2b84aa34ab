"""Calibration of the VZ4000 tracker to the world frame, and of the robot root frame in the world frame.

Both are a rigid fit ``target = R source + t`` from three or more markers whose positions are known in one frame
and measured in the other (Kabsch / least-squares rotation, :meth:`scipy.spatial.transform.Rotation.align_vectors`):

- **tracker** (``calibration`` block of ``config/vz4000.yaml``): markers at known *world* points; their *device*
  positions (metres, after ``units.scale_to_m``) are the source. The driver publishes world positions through the
  calibration it runs with, so device positions are recovered with the inverse of that calibration
  (:meth:`dmp_recognition.mocap.config.Calibration.to_device`), or given directly (``device_mm``).
- **robot** (``root_in_world`` of ``config/icub.yaml``): markers on the robot at known *robot root frame* points;
  their *world* positions (the calibrated stream) are the target. The result is the pose of the root frame in the
  world, ``p_world = R p_root + position`` (:class:`dmp_recognition.robot.transform.RootTransform`).

A fit is refused (:class:`CalibrationError`, one line that says what to do) with fewer than three points, points
(nearly) on one line, a residual above the limits, or markers that moved during the static recording. Readings
come from a recorded LCM log or from a live LCM stream over a few seconds (median of each marker's visible
positions). Results are written as a YAML block into a new file, or into an existing configuration (its block
replaced, the rest of the file kept as it is) with ``--force`` and a backup.

Command line: ``scripts/calibrate_vz4000`` (see ``--help`` and docs/lab_setup.md).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import re
import shutil
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
import yaml
from pydantic import Field

from dmp_recognition import schema
from dmp_recognition.mocap.errors import MocapError

Vec3 = tuple[float, float, float]
TRACKER_KEY = "calibration"
ROBOT_KEY = "root_in_world"


class CalibrationError(MocapError, ValueError):
    """A calibration cannot be computed or is refused (too few points, degenerate geometry, bad fit)."""


# ---------------------------------------------------------------------------------------------------------------
# configuration (points file)
# ---------------------------------------------------------------------------------------------------------------
@schema.section
@dataclass
class CalibrationLimits:
    """When a fit or a check is refused (millimetres) and what a static reading needs.

    ``max_rms_mm``: root-mean-square residual over the points; ``max_point_mm``: largest single residual;
    ``min_spread_mm``: RMS distance of the points from their best-fit line (smaller: nearly collinear, the
    rotation about that line is undetermined); ``max_motion_mm``: a marker whose readings spread more than this
    (95th percentile distance from their median) moved during the static recording; ``min_frames``: visible
    frames a marker needs.
    """

    max_rms_mm: Annotated[float, Field(gt=0, le=1000)] = 5.0
    max_point_mm: Annotated[float, Field(gt=0, le=1000)] = 10.0
    min_spread_mm: Annotated[float, Field(ge=0, le=10000)] = 50.0
    max_motion_mm: Annotated[float, Field(gt=0, le=1000)] = 3.0
    min_frames: Annotated[int, Field(ge=1, le=100000)] = 10


@schema.section
@dataclass
class CalibrationPoint:
    """One marker at a known point.

    ``marker``: a configured marker name or ``"TCM:LED"``; ``position_m``: the known position (world frame for
    the tracker, robot root frame for the robot), metres; ``device_mm``: optional tracker reading in the device
    frame, millimetres (used instead of a log); ``world_m``: optional measured world position, metres (robot).
    """

    marker: Annotated[str, Field(min_length=1)]
    position_m: tuple[float, float, float]
    device_mm: tuple[float, float, float] | None = None
    world_m: tuple[float, float, float] | None = None


@schema.section
@dataclass
class PointsFile:
    """A points file: ``points`` (list of :class:`CalibrationPoint`), optional ``limits`` and ``frame_id``."""

    points: list[CalibrationPoint] = field(default_factory=list)
    limits: CalibrationLimits = field(default_factory=CalibrationLimits)
    frame_id: Annotated[str, Field(min_length=1)] = "world"


def load_points(path: str | os.PathLike | None = None, extra: Iterable = (), limits: dict | None = None) -> PointsFile:
    """Points from a YAML file and/or ``extra`` ``(marker, x, y, z)`` tuples (metres), limits overridden.

    Raises
    ------
    schema.ConfigError
        Unknown key, wrong type, duplicate marker.
    """
    data = schema.load_yaml(path) if path else {}
    data = dict(data)
    pts = list(data.get("points") or [])
    for marker, *xyz in extra:
        try:
            pts.append({"marker": str(marker), "position_m": [float(v) for v in xyz]})
        except ValueError:
            raise schema.ConfigError("--point", f"{marker}: X Y Z must be numbers in metres, got {xyz}") from None
    data["points"] = pts
    if limits:
        data["limits"] = schema.merge(data.get("limits") or {}, {k: v for k, v in limits.items() if v is not None})
    pf = schema.validate(PointsFile, data, where=os.path.basename(str(path)) if path else "points")
    names = [p.marker for p in pf.points]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise schema.ConfigError("points", f"marker {dup[0]!r} is listed more than once")
    return pf


# ---------------------------------------------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------------------------------------------
@dataclass
class RigidFit:
    """``target = rotation @ source + translation`` fitted on named point pairs (metres).

    Attributes
    ----------
    names : list of str
    source, target : array, shape (N, 3)
    rotation : array, shape (3, 3)
    translation : array, shape (3,)
    residuals_m : array, shape (N,)
        ``|R source_i + t - target_i|``, metres.
    scale_ratio : float
        Spread of the target points over that of the source points (1 for consistent units).
    """

    names: list
    source: np.ndarray
    target: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    residuals_m: np.ndarray
    scale_ratio: float

    @property
    def rms_m(self) -> float:
        """Root-mean-square residual, metres."""
        return float(np.sqrt(np.mean(self.residuals_m**2)))

    @property
    def max_m(self) -> float:
        """Largest residual, metres."""
        return float(self.residuals_m.max())

    @property
    def matrix(self) -> np.ndarray:
        """Homogeneous 4x4 matrix of the transform."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation
        return m

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Transform source-frame points (m), shape (..., 3)."""
        return np.asarray(p, dtype=float) @ self.rotation.T + self.translation

    def rpy_deg(self) -> np.ndarray:
        """Rotation as extrinsic x-y-z angles (roll, pitch, yaw), degrees (the form of the YAML files)."""
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(self.rotation).as_euler("xyz", degrees=True)


def line_spread(points: np.ndarray) -> float:
    """RMS distance (m) of ``points`` (N, 3) from their best-fit straight line (0: collinear)."""
    c = points - points.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return float(math.sqrt(float(np.sum(s[1:] ** 2)) / points.shape[0]))


def _as_points(a, what: str) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise CalibrationError(f"{what} points must have shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise CalibrationError(f"{what} points contain NaN or inf")
    return p


def fit_rigid(source, target, names: list | None = None, min_spread_m: float = 0.05) -> RigidFit:
    """Least-squares rigid transform with ``target ~ R source + t`` (Kabsch, via scipy's ``align_vectors``).

    Parameters
    ----------
    source, target : array-like, shape (N, 3)
        Corresponding points, metres, N >= 3.
    names : list of str, optional
        Point names for messages (default: ``p0``, ``p1``, ...).
    min_spread_m : float, optional (default: 0.05)
        Refuse point sets whose RMS distance from their best-fit line is smaller (nearly collinear).

    Raises
    ------
    CalibrationError
        Fewer than three points, non-finite values, or (nearly) collinear points in either frame.
    """
    from scipy.spatial.transform import Rotation

    src, tgt = _as_points(source, "source"), _as_points(target, "target")
    names = list(names) if names is not None else [f"p{k}" for k in range(src.shape[0])]
    if src.shape != tgt.shape or len(names) != src.shape[0]:
        raise CalibrationError(f"{src.shape[0]} source points, {tgt.shape[0]} target points, {len(names)} names")
    if src.shape[0] < 3:
        raise CalibrationError(f"need at least 3 points not on one line, got {src.shape[0]}")
    for what, p in (("known", tgt), ("measured", src)):
        spread = line_spread(p)
        if spread < min_spread_m:
            raise CalibrationError(
                f"the {what} points are (nearly) on one line: {1000 * spread:.1f} mm RMS off their best line, "
                f"need >= {1000 * min_spread_m:.0f} mm; place the markers as a wide triangle (or more points)"
            )
    sc, tc = src.mean(axis=0), tgt.mean(axis=0)
    rot, _ = Rotation.align_vectors(tgt - tc, src - sc)
    R = rot.as_matrix()
    t = tc - R @ sc
    res = np.linalg.norm(src @ R.T + t - tgt, axis=1)
    ratio = float(np.linalg.norm(tgt - tc)) / max(float(np.linalg.norm(src - sc)), 1e-300)
    return RigidFit(names=names, source=src, target=tgt, rotation=R, translation=t, residuals_m=res, scale_ratio=ratio)


def suspect_point(fit: RigidFit, min_spread_m: float = 0.0) -> tuple | None:
    """The point whose removal lowers the RMS residual most (name, RMS without it, m), for four or more points."""
    n = len(fit.names)
    if n < 4:
        return None
    best = None
    for k in range(n):
        keep = [i for i in range(n) if i != k]
        try:
            f = fit_rigid(fit.source[keep], fit.target[keep], [fit.names[i] for i in keep], min_spread_m)
        except CalibrationError:
            continue
        if best is None or f.rms_m < best[1]:
            best = (fit.names[k], f.rms_m)
    return best


def check_fit(fit: RigidFit, limits: CalibrationLimits) -> None:
    """Raise :class:`CalibrationError` (naming the likely cause) when ``fit`` exceeds ``limits``."""
    rms_mm, max_mm = 1000 * fit.rms_m, 1000 * fit.max_m
    if rms_mm <= limits.max_rms_mm and max_mm <= limits.max_point_mm:
        return
    worst = fit.names[int(np.argmax(fit.residuals_m))]
    msg = (
        f"fit refused: RMS residual {rms_mm:.1f} mm (limit {limits.max_rms_mm:g}), point {worst!r} "
        f"{max_mm:.1f} mm off (limit {limits.max_point_mm:g})"
    )
    if not 0.9 < fit.scale_ratio < 1.1:
        msg += (
            f"; distances differ by a factor {fit.scale_ratio:.3g} between the frames: check the units "
            f"(units.scale_to_m, metres in the points file)"
        )
    else:
        sus = suspect_point(fit, limits.min_spread_mm / 1000)
        if sus is not None and 1000 * sus[1] <= limits.max_rms_mm:
            msg += (
                f"; without {sus[0]!r} the RMS is {1000 * sus[1]:.1f} mm: check that point's marker id and coordinates"
            )
        else:
            msg += "; check the marker ids (swapped markers?) and the known coordinates"
    raise CalibrationError(msg)


# ---------------------------------------------------------------------------------------------------------------
# readings: static marker positions from an LCM log or a live stream
# ---------------------------------------------------------------------------------------------------------------
@dataclass
class MarkerReading:
    """Median of one marker's visible positions over a static recording (metres, the stream's world frame)."""

    key: str
    name: str
    position: np.ndarray
    frames: int
    spread_m: float


def marker_key(tcm: int, led: int) -> str:
    """``"TCM:LED"`` identity of a marker."""
    return f"{int(tcm)}:{int(led)}"


def static_readings(frames: Iterable) -> dict:
    """:class:`MarkerReading` of every marker seen in ``frames`` (MarkerFrame-like objects).

    Returns a dict keyed by ``"TCM:LED"`` and, for configured markers, also by name (the same reading).
    """
    acc: dict = {}
    names: dict = {}
    for fr in frames:
        for k in range(len(fr.names)):
            key = marker_key(fr.tcm_id[k], fr.led_id[k])
            if fr.names[k]:
                names[key] = fr.names[k]
            p = np.asarray(fr.position[k], dtype=float)
            if bool(fr.visible[k]) and np.isfinite(p).all():
                acc.setdefault(key, []).append(p)
            else:
                acc.setdefault(key, [])
    out: dict = {}
    for key, ps in acc.items():
        if ps:
            a = np.asarray(ps)
            med = np.median(a, axis=0)
            spread = float(np.percentile(np.linalg.norm(a - med, axis=1), 95))
        else:
            med, spread = np.full(3, np.nan), math.nan
        r = MarkerReading(key=key, name=names.get(key, ""), position=med, frames=len(ps), spread_m=spread)
        out[key] = r
        if r.name:
            out[r.name] = r
    return out


def frames_from_log(path: str | os.PathLike, channel: str) -> list:
    """Every ``marker_frame_t`` on ``channel`` of the LCM log at ``path`` (as MarkerFrame)."""
    import lcm

    from dmp_recognition.mocap.lcm_io import decode_marker_frame

    if not os.path.isfile(path):
        raise CalibrationError(f"no LCM log at {path}")
    try:
        log = lcm.EventLog(str(path), "r")
    except (OSError, ValueError, RuntimeError) as exc:
        raise CalibrationError(f"cannot open LCM log {path}: {exc}") from exc
    out = []
    try:
        for ev in log:
            if ev.channel == channel:
                try:
                    out.append(decode_marker_frame(ev.data))
                except ValueError:
                    continue
    finally:
        log.close()
    if not out:
        raise CalibrationError(f"{path}: no marker frames on channel {channel!r}")
    return out


def frames_live(url: str | None, channel: str, seconds: float) -> list:
    """Marker frames received on ``channel`` of LCM ``url`` over ``seconds`` seconds."""
    from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame

    with LcmCollector(url, {channel: decode_marker_frame}) as col:
        time.sleep(seconds)
    frames = col.get(channel)
    if not frames:
        raise CalibrationError(
            f"no marker frames on {channel!r} of {url or 'the default LCM URL'} within "
            f"{seconds:g} s: is the driver running (scripts/vz4000_driver) with this --lcm-url?"
        )
    return frames


def select_readings(readings: dict, points: list, limits: CalibrationLimits) -> np.ndarray:
    """World positions (N, 3, metres) of ``points`` from ``readings``; refuses unseen or moving markers."""
    out = []
    for p in points:
        r = readings.get(p.marker)
        if r is None or r.frames == 0:
            seen = sorted({f"{v.key}" + (f" ({v.name})" if v.name else "") for v in readings.values() if v.frames})
            why = "not in the stream" if r is None else "never visible"
            raise CalibrationError(
                f"marker {p.marker!r} is {why} (markers seen: {', '.join(seen) or 'none'}); "
                "unconfigured markers appear as TCM:LED when the driver runs with "
                "publish_unconfigured: true"
            )
        if r.frames < limits.min_frames:
            raise CalibrationError(
                f"marker {p.marker!r} visible in {r.frames} frames, need {limits.min_frames}: "
                "record longer or clear its line of sight"
            )
        if 1000 * r.spread_m > limits.max_motion_mm:
            raise CalibrationError(
                f"marker {p.marker!r} moved during the recording ({1000 * r.spread_m:.1f} mm "
                f"spread, limit {limits.max_motion_mm:g}): fix it and record again"
            )
        out.append(r.position)
    return np.asarray(out, dtype=float).reshape(-1, 3)


# ---------------------------------------------------------------------------------------------------------------
# YAML output
# ---------------------------------------------------------------------------------------------------------------
def _fmt_vec(v, digits: int = 6) -> str:
    return "[" + ", ".join(f"{float(x):.{digits}f}" for x in v) + "]"


def _residual_comments(fit: RigidFit) -> list:
    lines = [f"# residuals: RMS {1000 * fit.rms_m:.2f} mm, max {1000 * fit.max_m:.2f} mm over {len(fit.names)} points"]
    lines += [f"#   {n}: {1000 * r:.2f} mm" for n, r in zip(fit.names, fit.residuals_m)]
    return lines


def tracker_block(fit: RigidFit, frame_id: str = "world", source: str = "") -> str:
    """The ``calibration:`` block of ``config/vz4000.yaml`` for ``fit`` (world <- device, metres)."""
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = [f"# measured by calibrate_vz4000 tracker, {when}" + (f", from {source}" if source else "")]
    body = [
        f"{TRACKER_KEY}:",
        f"  frame_id: {frame_id}",
        f"  rotation_rpy_deg: {_fmt_vec(fit.rpy_deg())}",
        f"  translation_m: {_fmt_vec(fit.translation)}",
    ]
    return "\n".join(head + _residual_comments(fit) + body) + "\n"


def robot_block(fit: RigidFit, source: str = "") -> str:
    """The ``root_in_world:`` block of ``config/icub.yaml`` for ``fit`` (world <- robot root, metres)."""
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = [
        f"# measured by calibrate_vz4000 robot, {when}" + (f", from {source}" if source else ""),
        "# pose of the robot root frame in the world frame: p_root = R^T (p_world - position)",
    ]
    body = [
        f"{ROBOT_KEY}:",
        f"  position: {_fmt_vec(fit.translation)}     # m",
        f"  rpy_deg: {_fmt_vec(fit.rpy_deg())}     # extrinsic x-y-z, degrees",
    ]
    return "\n".join(head + _residual_comments(fit) + body) + "\n"


_TOP_KEY = re.compile(r"^([A-Za-z_][\w-]*)\s*:")


def replace_block(text: str, key: str, block: str) -> str:
    """``text`` (YAML) with its top-level ``key:`` block replaced by ``block`` (appended when absent).

    The block runs from the ``key:`` line to the next line that starts a top-level key or a top-level comment;
    everything else in the file (comments, order, other sections) is kept as it is.
    """
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if (m := _TOP_KEY.match(ln)) and m.group(1) == key), None)
    if start is None:
        sep = "" if not text or text.endswith("\n\n") else ("\n" if text.endswith("\n") else "\n\n")
        return text + sep + block
    end = start + 1
    while end < len(lines) and (lines[end].startswith((" ", "\t")) or not lines[end].strip()):
        end += 1
    while end > start + 1 and not lines[end - 1].strip():  # keep the blank lines before the next section
        end -= 1
    return "".join(lines[:start]) + block + "".join(lines[end:])


def write_block(path: str | os.PathLike, key: str, block: str, force: bool = False) -> Path | None:
    """Write ``block`` into ``path``: a new file, or (``force``) replace the block of an existing one.

    An existing file is backed up first as ``<path>.<UTC time>.bak`` (returned). The result is parsed back
    before it replaces the file: a YAML error leaves the file untouched.

    Raises
    ------
    CalibrationError
        The file exists and ``force`` is False, or the result would not be valid YAML.
    """
    p = Path(path)
    backup = None
    text = ""
    if p.exists():
        if not force:
            raise CalibrationError(f"{p} exists: use --force to replace its {key!r} block (a backup is kept)")
        text = p.read_text(encoding="utf-8")
    new = replace_block(text, key, block)
    try:
        data = yaml.safe_load(new)
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{p}: the updated file would not be valid YAML ({exc}); nothing written") from None
    if not isinstance(data, dict) or key not in data:
        raise CalibrationError(f"{p}: the updated file has no top-level {key!r}; nothing written")
    if p.exists():
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
        backup = p.with_name(f"{p.name}.{stamp}.bak")
        shutil.copy2(p, backup)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(new, encoding="utf-8")
    os.replace(tmp, p)
    return backup


# ---------------------------------------------------------------------------------------------------------------
# the four operations
# ---------------------------------------------------------------------------------------------------------------
def calibrate_tracker(pf: PointsFile, readings: dict | None, device_calibration=None) -> RigidFit:
    """World <- device fit from the points file and the stream's static readings (world metres).

    ``device_calibration`` (:class:`dmp_recognition.mocap.config.Calibration`) is the calibration the driver
    ran with (its inverse recovers device positions); points with ``device_mm`` use that reading instead.
    """
    pts = pf.points
    need = [p for p in pts if p.device_mm is None]
    dev = {}
    if need:
        if readings is None:
            raise CalibrationError(
                f"no device reading for {need[0].marker!r}: give --log or --live, or device_mm in the points file"
            )
        world = select_readings(readings, need, pf.limits)
        back = device_calibration.to_device(world) if device_calibration is not None else world
        dev = {p.marker: back[i] for i, p in enumerate(need)}
    src = np.asarray(
        [np.asarray(p.device_mm) / 1000.0 if p.device_mm is not None else dev[p.marker] for p in pts]
    ).reshape(-1, 3)
    tgt = np.asarray([p.position_m for p in pts], dtype=float).reshape(-1, 3)
    fit = fit_rigid(src, tgt, [p.marker for p in pts], pf.limits.min_spread_mm / 1000)
    check_fit(fit, pf.limits)
    return fit


def calibrate_robot(pf: PointsFile, readings: dict | None) -> RigidFit:
    """World <- robot root fit: known root-frame points (source) and measured world positions (target)."""
    pts = pf.points
    need = [p for p in pts if p.world_m is None]
    meas = {}
    if need:
        if readings is None:
            raise CalibrationError(
                f"no world reading for {need[0].marker!r}: give --log or --live, or world_m in the points file"
            )
        world = select_readings(readings, need, pf.limits)
        meas = {p.marker: world[i] for i, p in enumerate(need)}
    tgt = np.asarray([p.world_m if p.world_m is not None else meas[p.marker] for p in pts], dtype=float).reshape(-1, 3)
    src = np.asarray([p.position_m for p in pts], dtype=float).reshape(-1, 3)
    fit = fit_rigid(src, tgt, [p.marker for p in pts], pf.limits.min_spread_mm / 1000)
    check_fit(fit, pf.limits)
    return fit


@dataclass
class CheckResult:
    """Errors (m) of measured against known points; ``ok`` when within the limits."""

    names: list
    errors_m: np.ndarray
    offsets_m: np.ndarray
    ok: bool

    @property
    def rms_m(self) -> float:
        """Root-mean-square error, metres."""
        return float(np.sqrt(np.mean(self.errors_m**2)))


def check_points(names: list, measured: np.ndarray, known: np.ndarray, limits: CalibrationLimits) -> CheckResult:
    """Compare measured with known positions (both (N, 3), metres, the same frame)."""
    off = np.asarray(measured, dtype=float) - np.asarray(known, dtype=float)
    err = np.linalg.norm(off, axis=1)
    ok = bool(1000 * np.sqrt(np.mean(err**2)) <= limits.max_rms_mm and 1000 * err.max() <= limits.max_point_mm)
    return CheckResult(names=list(names), errors_m=err, offsets_m=off, ok=ok)


# ---------------------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``scripts/calibrate_vz4000``."""
    p = argparse.ArgumentParser(
        prog="calibrate_vz4000",
        description="Calibrate the VZ4000 tracker to the world frame, or find the robot root in the world frame, "
        "from three or more markers at known points (rigid least-squares fit, residual per point), "
        "and check a calibration against known points.",
        epilog="Points file (YAML): points: [{marker: NAME or TCM:LED, position_m: [x, y, z]}, ...] and optional "
        "limits: {max_rms_mm, max_point_mm, min_spread_mm, max_motion_mm, min_frames}. Readings are the "
        "median of each marker over a static recording (--log) or a live stream (--live SECONDS).",
    )
    sub = p.add_subparsers(dest="mode", required=True, metavar="MODE")
    helps = {
        "tracker": "fit the tracker calibration (world <- device) from markers at known world points",
        "robot": "fit the robot root pose in the world from markers at known robot-frame points",
        "check": "report the error of the running tracker calibration at known world points",
        "check-robot": "report the error of root_in_world at known robot-frame points",
        "list": "list the markers seen (TCM:LED, name, frames, median world position)",
    }
    for mode, h in helps.items():
        s = sub.add_parser(mode, help=h, description=h)
        if mode != "list":
            s.add_argument("points", nargs="?", default=None, help="points file (YAML)")
            s.add_argument(
                "--point",
                nargs=4,
                action="append",
                default=[],
                metavar=("MARKER", "X", "Y", "Z"),
                help="a known point, metres (repeat; added to the points file)",
            )
        src = s.add_argument_group("readings (one of)")
        src.add_argument("--log", default=None, help="recorded LCM log of the static markers")
        src.add_argument("--live", type=float, default=None, metavar="SECONDS", help="listen to the live stream")
        s.add_argument("--lcm-url", default=None, help="LCM URL for --live (default: the driver config's)")
        s.add_argument("--channel", default=None, help="marker frame channel (default: the driver config's)")
        s.add_argument(
            "--driver-config",
            default=None,
            help="the vz4000 YAML the driver ran with (default: the package's config/vz4000.yaml)",
        )
        if mode in ("robot", "check-robot", "tracker", "check"):
            for opt, what in (
                ("max-rms-mm", "RMS residual limit, mm (5)"),
                ("max-point-mm", "largest residual limit, mm (10)"),
                ("min-spread-mm", "smallest spread off a line, mm (50)"),
                ("max-motion-mm", "static marker spread limit, mm (3)"),
            ):
                s.add_argument(f"--{opt}", type=float, default=None, help=what)
            s.add_argument("--min-frames", type=int, default=None, help="visible frames per marker (10)")
        if mode in ("tracker", "robot"):
            key = TRACKER_KEY if mode == "tracker" else ROBOT_KEY
            s.add_argument(
                "--out", default=None, help=f"write the {key!r} block to this YAML file (new file, or --force)"
            )
            s.add_argument(
                "--force",
                action="store_true",
                help=f"replace the {key!r} block of an existing --out file (a backup is kept)",
            )
        if mode == "check-robot":
            s.add_argument(
                "--robot-config", default=None, help="YAML with root_in_world (default: the package's config/icub.yaml)"
            )
    return p


def _read(args, cfg) -> dict | None:
    if args.log is not None and args.live is not None:
        raise CalibrationError("give only one of --log and --live")
    channel = args.channel or cfg.lcm.frames_channel
    if args.log is not None:
        return static_readings(frames_from_log(args.log, channel))
    if args.live is not None:
        if not 0 < args.live <= 600:
            raise CalibrationError(f"--live must be between 0 and 600 s, got {args.live:g}")
        return static_readings(frames_live(args.lcm_url or cfg.lcm.url, channel, args.live))
    return None


def _driver_config(path):
    from dmp_recognition.mocap.config import load_config

    return load_config(path)


def _print_fit(fit: RigidFit, what: str) -> None:
    print(f"{what}: {len(fit.names)} points, RMS residual {1000 * fit.rms_m:.2f} mm, max {1000 * fit.max_m:.2f} mm")
    for n, r in zip(fit.names, fit.residuals_m):
        print(f"  {n:>12s}: {1000 * r:7.2f} mm")


def _print_check(res: CheckResult, frame: str) -> None:
    for n, e, o in zip(res.names, res.errors_m, res.offsets_m):
        print(f"  {n:>12s}: {1000 * e:7.2f} mm  (offset {_fmt_vec(1000 * o, 1)} mm, {frame} frame)")
    verdict = "OK" if res.ok else "FAILED (outside the limits: calibrate again)"
    print(
        f"check {verdict}: RMS {1000 * res.rms_m:.2f} mm, max {1000 * res.errors_m.max():.2f} mm over "
        f"{len(res.names)} points"
    )


def _limits(args) -> dict:
    return {
        k: getattr(args, k, None)
        for k in ("max_rms_mm", "max_point_mm", "min_spread_mm", "max_motion_mm", "min_frames")
    }


def _run_list(readings: dict | None) -> int:
    if readings is None:
        raise CalibrationError("give --log or --live")
    rows = sorted({r.key: r for r in readings.values()}.values(), key=lambda r: [int(x) for x in r.key.split(":")])
    for r in rows:
        pos = _fmt_vec(r.position, 4) if r.frames else "never visible"
        spread = f"{1000 * r.spread_m:.1f} mm spread" if r.frames else ""
        print(f"{r.key:>9s}  {r.name or '-':<10s} {r.frames:6d} frames  {pos} m  {spread}")
    return 0


def _run_fit(args, cfg, pf: PointsFile, readings: dict | None) -> int:
    source = os.path.basename(args.log) if args.log else (f"{args.live:g} s live" if args.live else "points file")
    if args.mode == "tracker":
        fit = calibrate_tracker(pf, readings, cfg.calibration)
        _print_fit(fit, "tracker calibration (world <- device)")
        block, key = tracker_block(fit, pf.frame_id, source), TRACKER_KEY
        hint = "the driver's YAML (config/vz4000.yaml copy, --config)"
    else:
        fit = calibrate_robot(pf, readings)
        _print_fit(fit, "robot root in the world")
        block, key = robot_block(fit, source), ROBOT_KEY
        hint = "the robot YAML (config/icub.yaml copy, top-level key root_in_world)"
    if args.out:
        backup = write_block(args.out, key, block, force=args.force)
        print(f"wrote the {key!r} block to {args.out}" + (f" (backup {backup})" if backup else ""))
    else:
        print(f"\n# paste into {hint}:\n{block}", end="")
    return 0


def _run_check(args, cfg, pf: PointsFile, readings: dict | None) -> int:
    if readings is None:
        raise CalibrationError("check needs readings: give --log or --live")
    measured = select_readings(readings, pf.points, pf.limits)
    known = np.asarray([p.position_m for p in pf.points], dtype=float).reshape(-1, 3)
    names = [p.marker for p in pf.points]
    if args.mode == "check":
        res, frame = check_points(names, measured, known, pf.limits), "world"
    else:
        from dmp_recognition.paths import config_dir
        from dmp_recognition.robot.config import robot_config
        from dmp_recognition.robot.transform import RootTransform

        robot_cfg = schema.load_yaml(args.robot_config or config_dir() / "icub.yaml")
        root_block = schema.to_dict(robot_config(robot_cfg).root_in_world)  # the controller's defaults included
        root = RootTransform.from_config(root_block)
        in_root = np.asarray([root.world_to_root(m) for m in measured]).reshape(-1, 3)
        res, frame = check_points(names, in_root, known, pf.limits), "robot root"
    _print_check(res, frame)
    return 0 if res.ok else 1


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/calibrate_vz4000``; returns the exit code (2: refused or bad input, 1: check
    failed)."""
    args = build_parser().parse_args(argv)
    from dmp_recognition.mocap.errors import ConfigError as MocapConfigError
    from dmp_recognition.mocap.errors import LcmOpenError
    from dmp_recognition.robot.errors import RobotConfigError

    try:
        cfg = _driver_config(args.driver_config)
        if args.mode == "list":
            return _run_list(_read(args, cfg))
        pf = load_points(args.points, args.point, _limits(args))
        if not pf.points:
            raise CalibrationError("no points: give a points file or --point MARKER X Y Z (at least three)")
        readings = _read(args, cfg)
        if args.mode in ("tracker", "robot"):
            return _run_fit(args, cfg, pf, readings)
        return _run_check(args, cfg, pf, readings)
    except (CalibrationError, schema.ConfigError, MocapConfigError, RobotConfigError, LcmOpenError, OSError) as exc:
        print(f"calibrate_vz4000: error: {exc}", file=sys.stderr)
        return 2
