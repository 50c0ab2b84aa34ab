"""Tracker and robot-root calibration: the rigid fit on synthetic markers (noise, outlier, collinear points,
permutations), the refusals, static readings from LCM logs and a live stream, the YAML blocks, the CLI."""

import subprocess
import sys
import threading
import time
from pathlib import Path

import lcm
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from dmp_recognition import schema
from dmp_recognition.mocap.calibration import (
    CalibrationError,
    CalibrationLimits,
    PointsFile,
    calibrate_robot,
    calibrate_tracker,
    check_fit,
    fit_rigid,
    load_points,
    replace_block,
    static_readings,
)
from dmp_recognition.mocap.config import Calibration, load_config, parse_calibration
from dmp_recognition.mocap.lcm_io import open_lcm, to_lcm
from dmp_recognition.mocap.processing import MarkerFrame
from dmp_recognition.robot.transform import RootTransform
from dmp_recognition.testing.mocap import unique_lcm_url

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "calibrate_vz4000"
# world <- device of a tracker standing in front of the actor, slightly turned and tilted
TRUE_R = Rotation.from_euler("xyz", [95.0, 3.0, -88.0], degrees=True).as_matrix()
TRUE_T = np.array([1.55, 0.04, 1.27])
# five calibration points on a table and a stand (world, metres): not coplanar, not collinear
WORLD = np.array([[0.30, 0.30, 0.75], [0.30, -0.30, 0.75], [0.70, 0.00, 0.75], [0.50, 0.20, 1.20], [0.55, -0.25, 1.05]])
NAMES = ["c1", "c2", "c3", "c4", "c5"]


def device_of(world):
    """Device positions (m) of world points under the true calibration."""
    return (np.asarray(world) - TRUE_T) @ TRUE_R


def frames(world_by_marker: dict, n: int = 30, noise_m: float = 0.0, seed: int = 0, moving: str | None = None):
    """Static MarkerFrames (world positions as the driver publishes them), markers 1:11, 1:12, ..."""
    rng = np.random.default_rng(seed)
    names = list(world_by_marker)
    base = np.asarray([world_by_marker[k] for k in names], dtype=float)
    out = []
    for i in range(n):
        pos = base + rng.normal(0, noise_m, base.shape)
        if moving is not None:
            pos[names.index(moving)] += [0.002 * i, 0.0, 0.0]  # 2 mm per frame
        out.append(
            MarkerFrame(
                utime=1_700_000_000_000_000 + i * 33_333,
                device_time=i / 30.0,
                sequence=i,
                frame_id="world",
                tcm_id=np.ones(len(names), dtype=np.int32),
                led_id=np.arange(11, 11 + len(names), dtype=np.int32),
                names=names,
                position=pos,
                visible=np.ones(len(names), dtype=bool),
                status=np.zeros(len(names), dtype=np.int8),
            )
        )
    return out


def write_log(path: Path, frs: list, channel: str = "VZ4000_FRAMES") -> Path:
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for f in frs:
        log.write_event(f.utime, channel, to_lcm(f).encode())
    log.close()
    return path


def points_yaml(path: Path, known: np.ndarray, names=NAMES, extra: dict | None = None) -> Path:
    data = {"points": [{"marker": n, "position_m": [float(v) for v in p]} for n, p in zip(names, known)]}
    data.update(extra or {})
    path.write_text(yaml.safe_dump(data))
    return path


def run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=120)


def rot_err_deg(R):
    return float(np.degrees(Rotation.from_matrix(R @ TRUE_R.T).magnitude()))


# --------------------------------------------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------------------------------------------
def test_fit_recovers_the_transform_with_marker_noise_and_any_point_order():
    rng = np.random.default_rng(1)
    dev = device_of(WORLD) + rng.normal(0, 0.0005, WORLD.shape)  # 0.5 mm per axis
    fit = fit_rigid(dev, WORLD, NAMES)
    assert rot_err_deg(fit.rotation) < 0.2 and np.linalg.norm(fit.translation - TRUE_T) < 0.002
    assert 0 < 1000 * fit.rms_m < 2.0 and fit.residuals_m.shape == (5,)
    check_fit(fit, CalibrationLimits())  # accepted
    perm = rng.permutation(5)
    fit2 = fit_rigid(dev[perm], WORLD[perm], [NAMES[i] for i in perm])
    np.testing.assert_allclose(fit2.matrix, fit.matrix, atol=1e-9)
    np.testing.assert_allclose(dict(zip(fit2.names, fit2.residuals_m))["c3"], fit.residuals_m[2], atol=1e-9)
    exact = fit_rigid(device_of(WORLD[:3]), WORLD[:3])  # three points are enough
    np.testing.assert_allclose(exact.rotation, TRUE_R, atol=1e-9)
    np.testing.assert_allclose(exact.apply(device_of(WORLD)), WORLD, atol=1e-9)


def test_swapped_markers_outlier_and_unit_errors_are_refused_with_the_cause():
    dev = device_of(WORLD)
    swapped = dev[[1, 0, 2, 3, 4]]  # c1 and c2 ids swapped
    with pytest.raises(CalibrationError, match="fit refused.*marker ids"):
        check_fit(fit_rigid(swapped, WORLD, NAMES), CalibrationLimits())
    bad = dev.copy()
    bad[3] += [0.0, 0.03, 0.0]  # c4's world coordinate mistyped by 3 cm
    with pytest.raises(CalibrationError, match="without 'c4' the RMS is 0.0 mm"):
        check_fit(fit_rigid(bad, WORLD, NAMES), CalibrationLimits())
    with pytest.raises(CalibrationError, match="factor 0.001.*units"):
        check_fit(fit_rigid(dev * 1000, WORLD, NAMES), CalibrationLimits())  # device mm given as metres
    # a looser limit accepts the outlier: the threshold is configurable
    check_fit(fit_rigid(bad, WORLD, NAMES), CalibrationLimits(max_rms_mm=50, max_point_mm=50))


def test_degenerate_point_sets_are_refused():
    line = np.array([[0.3, 0.0, 0.8], [0.5, 0.0, 0.8], [0.7, 0.0, 0.8], [0.9, 0.0, 0.8001]])
    with pytest.raises(CalibrationError, match="on one line"):
        fit_rigid(device_of(line), line)
    with pytest.raises(CalibrationError, match="at least 3 points"):
        fit_rigid(device_of(WORLD[:2]), WORLD[:2])
    with pytest.raises(CalibrationError, match="NaN"):
        fit_rigid(np.full((3, 3), np.nan), WORLD[:3])
    tight = WORLD[:3] * 0.05  # a triangle of a few centimetres
    with pytest.raises(CalibrationError, match="on one line"):
        fit_rigid(device_of(tight), tight)
    fit_rigid(device_of(tight), tight, min_spread_m=0.001)  # accepted with a smaller min_spread


# --------------------------------------------------------------------------------------------------------------
# readings and the two calibrations
# --------------------------------------------------------------------------------------------------------------
def test_tracker_calibration_from_frames_published_through_another_calibration():
    running = Calibration()  # the driver ran with the identity: it published device metres
    running.matrix[:3, 3] = [0.1, -0.2, 0.3]  # ... and an arbitrary old offset
    pub = running.to_world(device_of(WORLD))
    readings = static_readings(frames(dict(zip(NAMES, pub)), noise_m=0.0003))
    assert readings["1:11"] is readings["c1"] and readings["c1"].frames == 30
    pf = schema.validate(PointsFile, {"points": [{"marker": n, "position_m": list(p)} for n, p in zip(NAMES, WORLD)]})
    fit = calibrate_tracker(pf, readings, running)
    assert rot_err_deg(fit.rotation) < 0.1 and np.linalg.norm(fit.translation - TRUE_T) < 0.001
    moving = static_readings(frames(dict(zip(NAMES, pub)), moving="c2"))
    with pytest.raises(CalibrationError, match="'c2' moved during the recording"):
        calibrate_tracker(pf, moving, running)
    with pytest.raises(CalibrationError, match=r"'c9' is not in the stream \(markers seen: 1:11 \(c1\)"):
        calibrate_tracker(
            schema.validate(PointsFile, {"points": [{"marker": "c9", "position_m": [0, 0, 0]}]}), readings, running
        )


def test_robot_root_calibration_matches_the_controller_transform():
    truth = RootTransform(position=[0.93, 0.05, 0.82], rpy_deg=[0.0, 2.0, 178.0])
    on_robot = np.array([[-0.05, 0.20, 0.30], [-0.05, -0.20, 0.30], [0.05, 0.0, 0.55], [-0.10, 0.10, 0.0]])
    world = np.asarray([truth.root_to_world(p) for p in on_robot])
    names = ["shoulder_l", "shoulder_r", "head", "waist"]
    pf = load_points(None, [(n, *p) for n, p in zip(names, on_robot)])
    fit = calibrate_robot(pf, static_readings(frames(dict(zip(names, world)), noise_m=0.0002)))
    got = RootTransform(position=fit.translation, rpy_deg=fit.rpy_deg())
    for p in WORLD:
        np.testing.assert_allclose(got.world_to_root(p), truth.world_to_root(p), atol=0.002)


def test_points_file_validation():
    with pytest.raises(schema.ConfigError, match="points.0.positon_m: unknown key"):
        schema.validate(PointsFile, {"points": [{"marker": "a", "position_m": [0, 0, 0], "positon_m": [0, 0, 0]}]})
    with pytest.raises(schema.ConfigError, match="listed more than once"):
        load_points(None, [("a", 0, 0, 0), ("a", 1, 0, 0)])
    with pytest.raises(schema.ConfigError, match="--point: b: X Y Z must be numbers"):
        load_points(None, [("b", "0.1", "x", "0")])


def test_replace_block_keeps_the_rest_of_the_file():
    text = (ROOT / "config" / "vz4000.yaml").read_text()
    new = replace_block(text, "calibration", "calibration:\n  frame_id: lab\n  translation_m: [1.0, 2.0, 3.0]\n")
    old, got = yaml.safe_load(text), yaml.safe_load(new)
    assert got["calibration"] == {"frame_id": "lab", "translation_m": [1.0, 2.0, 3.0]}
    assert {k: v for k, v in got.items() if k != "calibration"} == {k: v for k, v in old.items() if k != "calibration"}
    assert "# Rigid transform world <- tracker" in new and "# Markers by (TCM id, LED id)." in new
    appended = replace_block("a: 1\n", "root_in_world", "root_in_world:\n  position: [0, 0, 0]\n")
    assert yaml.safe_load(appended) == {"a": 1, "root_in_world": {"position": [0, 0, 0]}}


# --------------------------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------------------------
def test_cli_tracker_writes_a_block_the_driver_loads_and_check_reports_the_error(tmp_path):
    default = load_config().calibration  # the driver of this log ran with the package's calibration
    log = write_log(
        tmp_path / "static.lcmlog", frames(dict(zip(NAMES, default.to_world(device_of(WORLD)))), noise_m=0.0002)
    )
    pts = points_yaml(tmp_path / "points.yaml", WORLD)
    out = tmp_path / "my_vz4000.yaml"
    res = run("tracker", pts, "--log", log, "--out", out)
    assert res.returncode == 0, res.stderr
    assert "RMS residual" in res.stdout and all(f"{n}:" in res.stdout for n in NAMES)
    cal = parse_calibration(yaml.safe_load(out.read_text())["calibration"])
    assert rot_err_deg(cal.rotation) < 0.05 and np.linalg.norm(cal.translation - TRUE_T) < 0.001
    # never overwritten without --force
    res = run("tracker", pts, "--log", log, "--out", out)
    assert res.returncode == 2 and "use --force" in res.stderr and "Traceback" not in res.stderr
    # into a full copy of the driver configuration: block replaced, rest kept, backup written
    full = tmp_path / "full.yaml"
    full.write_text((ROOT / "config" / "vz4000.yaml").read_text())
    res = run("tracker", pts, "--log", log, "--out", full, "--force")
    assert res.returncode == 0, res.stderr
    backups = list(tmp_path.glob("full.yaml.*.bak"))
    assert len(backups) == 1 and backups[0].read_text() == (ROOT / "config" / "vz4000.yaml").read_text()
    loaded = load_config(full)
    assert loaded.markers == load_config().markers
    np.testing.assert_allclose(loaded.calibration.matrix, cal.matrix, atol=1e-6)
    # check: the stream of a driver running with the new calibration is within a millimetre
    good = write_log(
        tmp_path / "good.lcmlog",
        frames(dict(zip(NAMES, loaded.calibration.to_world(device_of(WORLD)))), noise_m=0.0002),
    )
    res = run("check", pts, "--log", good)
    assert res.returncode == 0 and "check OK" in res.stdout, res.stdout + res.stderr
    res = run("check", pts, "--log", log)  # the old calibration: far off
    assert res.returncode == 1 and "check FAILED" in res.stdout
    # refusals on the command line: one line, exit 2
    res = run("tracker", "--point", "c1", 0.3, 0.3, 0.75, "--point", "c2", 0.3, -0.3, 0.75, "--log", log)
    assert res.returncode == 2 and "at least 3 points" in res.stderr and len(res.stderr.splitlines()) == 1
    res = run("tracker", pts, "--log", tmp_path / "missing.lcmlog")
    assert res.returncode == 2 and "no LCM log" in res.stderr
    res = run("list", "--log", log)
    assert res.returncode == 0 and "1:11  c1" in res.stdout and "30 frames" in res.stdout


def test_cli_robot_block_loads_as_root_in_world_and_check_robot(tmp_path):
    truth = RootTransform(position=[1.02, -0.04, 0.80], rpy_deg=[0.0, 0.0, 3.0])
    on_robot = np.array([[-0.05, 0.20, 0.30], [-0.05, -0.20, 0.30], [0.05, 0.0, 0.55], [-0.10, 0.10, 0.0]])
    names = ["sl", "sr", "hd", "ws"]
    log = write_log(tmp_path / "robot.lcmlog", frames({n: truth.root_to_world(p) for n, p in zip(names, on_robot)}))
    pts = points_yaml(tmp_path / "robot_points.yaml", on_robot, names)
    icub = tmp_path / "icub.yaml"
    icub.write_text((ROOT / "config" / "icub.yaml").read_text())
    res = run("check-robot", pts, "--log", log, "--robot-config", icub)  # the shipped root pose: off
    assert res.returncode == 1 and "check FAILED" in res.stdout
    res = run("robot", pts, "--log", log, "--out", icub, "--force")
    assert res.returncode == 0, res.stderr
    data = yaml.safe_load(icub.read_text())
    got = RootTransform.from_config(data["root_in_world"])
    np.testing.assert_allclose(got.position, truth.position, atol=1e-5)
    np.testing.assert_allclose(got.rotation, truth.rotation, atol=1e-5)
    shipped_text = (ROOT / "config" / "icub.yaml").read_text()
    shipped = yaml.safe_load(shipped_text) or {}
    assert {k: v for k, v in data.items() if k != "root_in_world"} == {
        k: v for k, v in shipped.items() if k != "root_in_world"
    }
    assert shipped_text.splitlines()[0] in icub.read_text()  # the file's comments are kept
    res = run("check-robot", pts, "--log", log, "--robot-config", icub)
    assert res.returncode == 0 and "check OK" in res.stdout
    res = run("robot", pts, "--log", log)  # no --out: the block to paste is printed
    assert res.returncode == 0 and "root_in_world:\n  position:" in res.stdout


def test_cli_live_stream(tmp_path):
    url = unique_lcm_url()
    default = load_config().calibration
    frs = frames(dict(zip(NAMES, default.to_world(device_of(WORLD)))), n=2000, noise_m=0.0002)
    stop = threading.Event()

    def publish():
        lc = open_lcm(url)
        for f in frs:
            if stop.is_set():
                break
            lc.publish("VZ4000_FRAMES", to_lcm(f).encode())
            time.sleep(0.01)

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    try:
        res = run("tracker", points_yaml(tmp_path / "p.yaml", WORLD), "--live", 2.0, "--lcm-url", url)
    finally:
        stop.set()
        th.join(timeout=5)
    assert res.returncode == 0, res.stderr
    block = yaml.safe_load(res.stdout.split("# paste into", 1)[1].split("\n", 1)[1])
    cal = parse_calibration(block["calibration"])
    assert rot_err_deg(cal.rotation) < 0.05
    res = run("check", points_yaml(tmp_path / "p.yaml", WORLD), "--live", 0.5, "--lcm-url", unique_lcm_url())
    assert res.returncode == 2 and "no marker frames" in res.stderr and "is the driver running" in res.stderr


def test_the_offline_calibration_commands_of_the_lab_guide_run_as_written(tmp_path):
    import re

    blocks = re.findall(r"```bash\n(.*?)```", (ROOT / "docs" / "lab_setup.md").read_text(), re.S)
    typed = [b for b in blocks if "_typed.yaml" in b and not b.startswith("# needs hardware")]
    assert len(typed) == 2
    for name in ("config", "scripts"):
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / "build" / "lab").mkdir(parents=True)
    (tmp_path / "build" / "lab" / "my_vz4000.yaml").write_text((ROOT / "config" / "vz4000.yaml").read_text())
    for block in typed:
        res = subprocess.run(["bash", "-e", "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and "wrote the" in res.stdout, res.stdout + res.stderr
    # the typed readings are those of the shipped calibration and robot pose, with sub-millimetre noise
    cal = load_config(tmp_path / "build" / "lab" / "my_vz4000.yaml").calibration
    ref = load_config().calibration
    assert np.linalg.norm(cal.translation - ref.translation) < 0.002
    assert np.degrees(Rotation.from_matrix(cal.rotation @ ref.rotation.T).magnitude()) < 0.2
    root = yaml.safe_load((tmp_path / "build" / "lab" / "my_icub.yaml").read_text())["root_in_world"]
    from dmp_recognition.robot.config import robot_config

    shipped = robot_config(yaml.safe_load((ROOT / "config" / "icub.yaml").read_text()) or {}).root_in_world
    np.testing.assert_allclose(root["position"], shipped.position, atol=0.002)
    np.testing.assert_allclose(root["rpy_deg"], shipped.rpy_deg, atol=0.2)
