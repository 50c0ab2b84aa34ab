"""LCM log tools: read marker frames from an LCM log, turn a recording into trials of the on-disk format, and
run the wheel's ``lcm-logger`` as a child process.

Recording: ``lcm-logger --lcm-url=URL FILE`` (or :class:`LcmLoggerProcess`). Replay: ``lcm-logplayer`` or
:func:`read_marker_log`. Conversion (``scripts/lcm_log_to_trials``): the wrist's positions are put on a uniform
time grid at the frame rate (missing frames NaN), motions are segmented with
:func:`dmp_recognition.preprocessing.segment_motions` (speed threshold 0.05 m/s, minimum rest, minimum motion
duration), segments that are mostly unobserved (interpolated across an occlusion) are skipped, each motion is
padded with some of the surrounding rest (trials include rests so that trimming matters), labelled from the
command line (one label for all, a labels file, or the simulator's trial events recorded in the log) and
written with :func:`dmp_recognition.datasets.trials.write_trials`.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, write_trials
from dmp_recognition.mocap.config import DEFAULT_FRAMES_CHANNEL, DEFAULT_SIM_EVENTS_CHANNEL
from dmp_recognition.mocap.errors import LogToolError

DEFAULT_SPEED_THRESHOLD = 0.05  # m/s, the paper's trimming threshold
DEFAULT_MIN_REST_S = 0.3
DEFAULT_MIN_MOTION_S = 0.3
DEFAULT_PAD_S = 0.5
DEFAULT_MIN_VISIBLE_FRACTION = 0.8


@dataclass
class MarkerLog:
    """Marker frames of one LCM log channel, as arrays.

    Attributes
    ----------
    utime : array of int64, shape (N,)
        Host receive times, microseconds since the Unix epoch.
    device_time : array, shape (N,)
        Device times, seconds (NaN when absent).
    sequence : array of int64, shape (N,)
    names : list of str
        Configured marker names seen in the log.
    positions : dict of str to array, shape (N, 3)
        World positions in metres, NaN where the marker was not visible or absent.
    """

    utime: np.ndarray
    device_time: np.ndarray
    sequence: np.ndarray
    names: list
    positions: dict
    path: str = ""
    channel: str = DEFAULT_FRAMES_CHANNEL

    def __len__(self) -> int:
        return int(self.utime.shape[0])

    def times(self, source: str = "auto") -> np.ndarray:
        """Frame times in seconds: ``"device"`` time, ``"host"`` receive time, or ``"auto"`` (device time when
        it is finite everywhere and non-decreasing, else host time)."""
        host = self.utime.astype(np.float64) * 1e-6
        if source == "host":
            return host
        dev_ok = np.isfinite(self.device_time).all() and (len(self) < 2 or (np.diff(self.device_time) >= 0).all())
        if source == "device":
            if not dev_ok:
                raise LogToolError("device time is missing or not monotonic in this log; use --time host")
            return self.device_time.copy()
        if source != "auto":
            raise LogToolError(f"time source must be device, host or auto, got {source!r}")
        return self.device_time.copy() if dev_ok else host


@dataclass
class Segment:
    """One motion found in a log: grid index range and times (s, the log's time base)."""

    start: int
    stop: int
    motion_start: int
    motion_stop: int
    t_start: float
    t_stop: float
    utime_start: int
    utime_stop: int
    visible_fraction: float
    label: tuple = (None, None)
    meta: dict = field(default_factory=dict)


def read_marker_log(path: str | os.PathLike, channel: str = DEFAULT_FRAMES_CHANNEL) -> MarkerLog:
    """All ``marker_frame_t`` events of ``channel`` in the LCM log at ``path``.

    Raises
    ------
    LogToolError
        The file cannot be read, or holds no frame on ``channel``.
    """
    import lcm

    from dmp_recognition_lcm import marker_frame_t

    path = str(path)
    if not os.path.isfile(path):
        raise LogToolError(f"no LCM log at {path}")
    try:
        log = lcm.EventLog(path, "r")
    except (OSError, ValueError, RuntimeError) as exc:
        raise LogToolError(f"cannot open LCM log {path}: {exc}") from exc
    utime, dev, seq, rows = [], [], [], []
    names: list = []
    bad = 0
    try:
        for ev in log:
            if ev.channel != channel:
                continue
            try:
                msg = marker_frame_t.decode(ev.data)
            except ValueError:
                bad += 1
                continue
            utime.append(msg.utime)
            dev.append(msg.device_time)
            seq.append(msg.sequence)
            frame = {}
            for name, p, vis in zip(msg.name, msg.position, msg.visible):
                if not name:
                    continue
                if name not in names:
                    names.append(name)
                frame[name] = p if vis else None
            rows.append(frame)
    finally:
        log.close()
    if not rows:
        extra = f" ({bad} events on it did not decode as marker_frame_t)" if bad else ""
        raise LogToolError(f"{path}: no marker frames on channel {channel!r}{extra}")
    n = len(rows)
    positions = {name: np.full((n, 3), np.nan) for name in names}
    for i, frame in enumerate(rows):
        for name, p in frame.items():
            if p is not None:
                positions[name][i] = p
    return MarkerLog(utime=np.asarray(utime, dtype=np.int64), device_time=np.asarray(dev, dtype=float),
                     sequence=np.asarray(seq, dtype=np.int64), names=names, positions=positions, path=path,
                     channel=channel)


def read_sim_events(path: str | os.PathLike, channel: str = DEFAULT_SIM_EVENTS_CHANNEL) -> list:
    """Simulator trial events (``sim_trial_event_t``) recorded in a log, as dicts in log order."""
    import lcm

    from dmp_recognition_lcm import sim_trial_event_t

    out = []
    log = lcm.EventLog(str(path), "r")
    try:
        for ev in log:
            if ev.channel != channel:
                continue
            m = sim_trial_event_t.decode(ev.data)
            out.append({"utime": m.utime, "event": m.event, "trial_index": m.trial_index,
                        "num_trials": m.num_trials, "trial_id": m.trial_id, "behaviour": m.behaviour,
                        "object": m.object, "device_time": m.device_time, "num_frames": m.num_frames})
    finally:
        log.close()
    return out


def estimate_rate(t: np.ndarray) -> float:
    """Frame rate (Hz, rounded to 0.01 Hz) from the median time step of ``t`` (s)."""
    dts = np.diff(np.unique(t))
    if dts.size == 0:
        raise LogToolError("need at least two distinct frame times to estimate the rate")
    return round(1.0 / float(np.median(dts)), 2)


def to_grid(t: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Uniform grid for frame times ``t`` (s): grid times (G,) and each frame's grid index (N,)."""
    if t.shape[0] == 0:
        raise LogToolError("no frames")
    k = np.round((t - t[0]) * rate_hz).astype(np.int64)
    if (k < 0).any():
        raise LogToolError("frame times go backwards; use --time host")
    g = int(k.max()) + 1
    return t[0] + np.arange(g) / rate_hz, k


def segment_log(log: MarkerLog, wrist: str = "wrist", speed_threshold: float = DEFAULT_SPEED_THRESHOLD,
                min_rest_s: float = DEFAULT_MIN_REST_S, min_motion_s: float = DEFAULT_MIN_MOTION_S,
                pad_s: float = DEFAULT_PAD_S, min_visible_fraction: float = DEFAULT_MIN_VISIBLE_FRACTION,
                rate_hz: float | None = None, time_source: str = "auto") -> tuple:
    """Motions of marker ``wrist`` in the log.

    Returns
    -------
    segments : list of Segment
        Kept motions, in time order, padded by up to ``pad_s`` seconds of rest on each side (never beyond
        half-way to the neighbouring motion).
    skipped : list of Segment
        Speed runs dropped because less than ``min_visible_fraction`` of their frames were observed.
    grid : dict
        ``t`` (G,) grid times, ``hand`` (G, 3), ``utime`` (G,), ``frame`` (G,) log frame index (-1: none),
        ``rate_hz``.
    """
    from dmp_recognition.preprocessing import PreprocessingError, segment_motions

    if wrist not in log.positions:
        raise LogToolError(f"no marker named {wrist!r} in the log (names: {log.names})")
    t = log.times(time_source)
    rate = rate_hz or estimate_rate(t)
    tg, k = to_grid(t, rate)
    hand = np.full((tg.shape[0], 3), np.nan)
    frame = np.full(tg.shape[0], -1, dtype=np.int64)
    hand[k] = log.positions[wrist]
    frame[k] = np.arange(len(log))
    ut = np.interp(np.arange(tg.shape[0]), k, log.utime.astype(np.float64)).astype(np.int64)
    observed = np.isfinite(hand).all(axis=1)
    if observed.sum() < 2:
        raise LogToolError(f"marker {wrist!r} is visible in fewer than two frames")
    try:
        runs = segment_motions(tg, hand, threshold=speed_threshold, min_rest_s=min_rest_s,
                               min_motion_s=min_motion_s)
    except PreprocessingError as exc:
        raise LogToolError(f"cannot segment the wrist motion: {exc}") from exc
    kept, skipped = [], []
    for a, b in runs:
        frac = float(observed[a:b].mean())
        (kept if frac >= min_visible_fraction else skipped).append((a, b, frac))
    pad = int(round(pad_s * rate))
    segments = []
    for i, (a, b, frac) in enumerate(kept):
        lo_limit = 0 if i == 0 else (kept[i - 1][1] + a) // 2
        hi_limit = tg.shape[0] if i == len(kept) - 1 else (b + kept[i + 1][0]) // 2
        s0, s1 = max(a - pad, lo_limit), min(b + pad, hi_limit)
        segments.append(Segment(start=s0, stop=s1, motion_start=a, motion_stop=b, t_start=float(tg[s0]),
                                t_stop=float(tg[s1 - 1]), utime_start=int(ut[s0]), utime_stop=int(ut[s1 - 1]),
                                visible_fraction=frac))
    skipped_segs = [Segment(start=a, stop=b, motion_start=a, motion_stop=b, t_start=float(tg[a]),
                            t_stop=float(tg[b - 1]), utime_start=int(ut[a]), utime_stop=int(ut[b - 1]),
                            visible_fraction=frac) for a, b, frac in skipped]
    return segments, skipped_segs, {"t": tg, "hand": hand, "utime": ut, "frame": frame, "rate_hz": rate}


def read_labels_file(path: str | os.PathLike) -> list:
    """Labels ``[(behaviour, object), ...]`` from a file.

    Accepted: JSON (a list of ``[behaviour, object]`` pairs or of objects with ``behaviour`` and ``object``,
    or a mapping with such a ``trials`` list, e.g. the sidecar of the shipped log), or text with one
    ``behaviour,object`` (or ``behaviour object``) per line (``#`` comments).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise LogToolError(f"cannot read labels file {p}: {exc}") from exc
    items = None
    if p.suffix.lower() == ".json" or text.lstrip().startswith(("[", "{")):
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise LogToolError(f"{p}: invalid JSON: {exc}") from exc
        items = data.get("trials") if isinstance(data, dict) else data
        if not isinstance(items, list):
            raise LogToolError(f"{p}: expected a list of labels or a mapping with 'trials'")
        out = []
        for k, it in enumerate(items):
            if isinstance(it, dict) and "behaviour" in it and "object" in it:
                out.append((it["behaviour"], it["object"]))
            elif isinstance(it, (list, tuple)) and len(it) == 2:
                out.append((it[0], it[1]))
            else:
                raise LogToolError(f"{p}: label {k} is neither [behaviour, object] nor {{behaviour, object}}")
        return [(str(b), str(o)) for b, o in out]
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [s.strip() for s in line.replace(",", " ").split()]
        if len(parts) != 2:
            raise LogToolError(f"{p}:{n}: expected 'behaviour,object', got {line!r}")
        out.append((parts[0], parts[1]))
    return out


def labels_from_sim_events(segments: list, events: list) -> list:
    """Label each segment with the simulator trial whose [start, end] host times overlap it most."""
    starts = {e["trial_index"]: e for e in events if e["event"] == "start"}
    ends = {e["trial_index"]: e for e in events if e["event"] == "end"}
    spans = [(i, starts[i]["utime"], ends[i]["utime"], starts[i]) for i in sorted(starts) if i in ends]
    if not spans:
        raise LogToolError("the log holds no simulator trial events (start/end pairs)")
    labels = []
    for s in segments:
        best, best_overlap = None, 0
        for _, a, b, ev in spans:
            overlap = min(b, s.utime_stop) - max(a, s.utime_start)
            if overlap > best_overlap:
                best, best_overlap = ev, overlap
        if best is None:
            raise LogToolError(f"motion at t = {s.t_start:.2f} .. {s.t_stop:.2f} s overlaps no simulator trial")
        labels.append((best["behaviour"] or None, best["object"] or None))
        s.meta["sim_trial_id"] = best["trial_id"]
    return labels


def log_to_trials(log: MarkerLog, wrist: str = "wrist", objects: list | None = None, labels: list | None = None,
                  behaviour: str | None = None, obj: str | None = None, split: str | None = None,
                  id_prefix: str = "log", sim_events: list | None = None, **segment_kw) -> tuple:
    """Trials of the on-disk format from a marker log.

    Parameters
    ----------
    log : MarkerLog
    wrist : str, optional (default: "wrist")
        Name of the tracked end-effector marker (becomes ``hand``).
    objects : list of str, optional
        Object marker names (default: every other named marker in the log).
    labels : list of (behaviour, object), optional
        One label per motion, in time order.
    behaviour, obj : str, optional
        One label for every motion (used when ``labels`` and ``sim_events`` are None).
    split : str, optional
        Split assigned to every trial.
    sim_events : list of dict, optional
        Simulator trial events (:func:`read_sim_events`) to label motions by time overlap.
    **segment_kw
        Passed to :func:`segment_log` (speed_threshold, min_rest_s, min_motion_s, pad_s, rate_hz, time_source,
        min_visible_fraction).

    Returns
    -------
    trial_set : TrialSet
    segments : list of Segment
    skipped : list of Segment
    """
    segments, skipped, grid = segment_log(log, wrist=wrist, **segment_kw)
    if not segments:
        raise LogToolError(f"no motion of {wrist!r} above {segment_kw.get('speed_threshold', 0.05)} m/s in the log")
    objects = [n for n in log.names if n != wrist] if objects is None else list(objects)
    for name in objects:
        if name not in log.positions:
            raise LogToolError(f"no marker named {name!r} in the log (names: {log.names})")
    if labels is None and sim_events is not None:
        labels = labels_from_sim_events(segments, sim_events)
    if labels is None:
        labels = [(behaviour, obj)] * len(segments)
    if len(labels) != len(segments):
        found = ", ".join(f"{s.t_start - grid['t'][0]:.2f}-{s.t_stop - grid['t'][0]:.2f} s" for s in segments)
        raise LogToolError(f"{len(labels)} labels for {len(segments)} motions found ({found})")
    frame = grid["frame"]
    trials = []
    for k, (s, (b, o)) in enumerate(zip(segments, labels)):
        if o is not None and o not in objects:
            raise LogToolError(f"label object {o!r} of motion {k} is not among the object markers {objects}")
        rows = frame[s.start:s.stop]
        obj_pos = {}
        for name in objects:
            vals = log.positions[name][rows[rows >= 0]]
            vals = vals[np.isfinite(vals).all(axis=1)]
            if vals.shape[0] == 0:
                vals = log.positions[name][np.isfinite(log.positions[name]).all(axis=1)]
            if vals.shape[0] == 0:
                raise LogToolError(f"object marker {name!r} is never visible in the log")
            obj_pos[name] = vals.mean(axis=0)
        t = grid["t"][s.start:s.stop]
        tid = f"{id_prefix}_{k:03d}" + (f"_{b}_{o}" if b and o else "")
        meta = {"source_log": os.path.basename(log.path), "channel": log.channel, "log_time_start": float(t[0]),
                "utime_start": s.utime_start, "utime_stop": s.utime_stop,
                "motion_start_time": float(grid["t"][s.motion_start] - t[0]),
                "motion_end_time": float(grid["t"][s.motion_stop - 1] - t[0]),
                "visible_fraction": s.visible_fraction, **s.meta}
        try:
            trials.append(Trial(t=t - t[0], hand=grid["hand"][s.start:s.stop], objects=obj_pos, behaviour=b,
                                object=o, trial_id=tid, split=split, meta=meta))
        except TrialFormatError as exc:
            raise LogToolError(str(exc)) from exc
    behaviours = sorted({b for b, _ in labels if b})
    ts = TrialSet(trials=trials, objects=objects, behaviours=behaviours, rate_hz=float(grid["rate_hz"]), dim=3,
                  description=f"segmented from LCM log {os.path.basename(log.path)}",
                  generator={"name": "dmp_recognition.mocap.logtools.log_to_trials", "source_log": log.path,
                             "wrist": wrist, **{k: v for k, v in segment_kw.items() if v is not None}})
    return ts, segments, skipped


class LcmLoggerProcess:
    """``lcm-logger`` of the lcm wheel recording ``url`` into ``path`` (child process in its own group).

    The venv's ``lcm-logger`` is a Python wrapper; killing it would leave the real logger running, so this starts
    the real binary (``lcm.LCM_BIN_DIR``) directly and stops it with SIGTERM, which flushes the log.
    """

    def __init__(self, url: str, path: str | os.PathLike, channel: str = ".*", force: bool = True) -> None:
        import lcm

        self.binary = os.path.join(lcm.LCM_BIN_DIR, "lcm-logger")
        if not os.path.isfile(self.binary):
            raise LogToolError(f"lcm-logger not found at {self.binary}")
        self.url, self.path, self.channel, self.force = url, str(path), channel, force
        self.proc: subprocess.Popen | None = None

    def start(self, settle_s: float = 0.3) -> LcmLoggerProcess:
        """Start logging; waits ``settle_s`` seconds so that the logger has subscribed."""
        cmd = [self.binary, f"--lcm-url={self.url}", f"--channel={self.channel}", "--quiet"]
        if self.force:
            cmd.append("--force")
        cmd.append(self.path)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        time.sleep(settle_s)
        if self.proc.poll() is not None:
            err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr else ""
            raise LogToolError(f"lcm-logger exited at start ({self.proc.returncode}): {err.strip()}")
        return self

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM (flushes the log) and wait; returns the exit code."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr:
            self.proc.stderr.close()
        return int(self.proc.returncode)

    def __enter__(self) -> LcmLoggerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# -------------------------------------------------------------------------------------------------------------
# command line
# -------------------------------------------------------------------------------------------------------------

def merge_into_existing(folder, new, replace: bool = False):
    """``new`` trials appended to the trial set already in ``folder`` (nothing recorded before is lost).

    Raises :class:`LogToolError` when dimensions or object names differ, or when a trial id is already there
    (unless ``replace``: then the new trial replaces the old one).
    """
    from dmp_recognition.datasets.trials import TrialSet, read_trials

    old = read_trials(folder)
    if old.dim != new.dim or set(old.objects) != set(new.objects):
        raise LogToolError(f"{folder} holds {old.dim}-D trials with objects {old.objects}; the log gives "
                           f"{new.dim}-D with {new.objects}")
    clash = {t.trial_id for t in old.trials} & {t.trial_id for t in new.trials}
    if clash and not replace:
        raise LogToolError(f"trial ids {sorted(clash)[:3]} are already in {folder} (use --prefix, or --force to "
                           "replace them)")
    keep = [t for t in old.trials if t.trial_id not in clash]
    behaviours = list(old.behaviours) + [b for b in new.behaviours if b not in old.behaviours]
    return TrialSet(trials=keep + list(new.trials), objects=list(old.objects), behaviours=behaviours,
                    rate_hz=old.rate_hz, dim=old.dim, units=old.units, description=old.description,
                    generator=old.generator)

def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``scripts/lcm_log_to_trials``."""
    p = argparse.ArgumentParser(
        prog="lcm_log_to_trials",
        description="Convert an LCM log of VZ4000 marker frames into trials of the on-disk trial format: the "
                    "wrist motion is segmented by a speed threshold and each motion becomes one labelled trial.")
    p.add_argument("log", help="LCM log file (lcm-logger output)")
    p.add_argument("out", help="output trial folder (manifest.json + trials/)")
    p.add_argument("--channel", default=DEFAULT_FRAMES_CHANNEL, help="marker frame channel")
    p.add_argument("--wrist", default="wrist", help="name of the wrist marker")
    p.add_argument("--objects", nargs="+", default=None, help="object marker names (default: all others)")
    lab = p.add_argument_group("labels (one of)")
    lab.add_argument("--behaviour", default=None, help="behaviour label of every motion (e.g. R)")
    lab.add_argument("--object", dest="obj", default=None, help="object label of every motion (e.g. LO)")
    lab.add_argument("--labels", default=None,
                     help="labels file: JSON list / sidecar, or 'behaviour,object' lines, one per motion")
    lab.add_argument("--labels-from-sim", nargs="?", const=DEFAULT_SIM_EVENTS_CHANNEL, default=None,
                     metavar="CHANNEL", help="label from the simulator's trial events recorded in the log")
    p.add_argument("--split", default=None, choices=("train", "test"), help="split of every trial")
    p.add_argument("--speed-threshold", type=float, default=DEFAULT_SPEED_THRESHOLD, help="m/s (0.05)")
    p.add_argument("--min-rest", type=float, default=DEFAULT_MIN_REST_S, help="shortest rest between motions, s")
    p.add_argument("--min-motion", type=float, default=DEFAULT_MIN_MOTION_S, help="shortest motion, s")
    p.add_argument("--pad", type=float, default=DEFAULT_PAD_S, help="rest kept before / after each motion, s")
    p.add_argument("--min-visible", type=float, default=DEFAULT_MIN_VISIBLE_FRACTION,
                   help="skip motions with a smaller fraction of observed wrist frames")
    p.add_argument("--rate", type=float, default=None, help="frame rate, Hz (default: estimated)")
    p.add_argument("--time", choices=("auto", "device", "host"), default="auto", help="time base of the trials")
    p.add_argument("--prefix", default=None, help="trial id prefix (default: the log's file stem)")
    p.add_argument("--force", action="store_true",
                   help="replace trials whose ids are already in the folder / write into a non-trial folder")
    return p


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/lcm_log_to_trials``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        given = [args.labels is not None, args.labels_from_sim is not None,
                 args.behaviour is not None or args.obj is not None]
        if sum(given) > 1:
            raise LogToolError("give only one of --labels, --labels-from-sim, --behaviour/--object")
        out = Path(args.out)
        has_manifest = (out / "manifest.json").is_file()
        if out.exists() and any(out.iterdir()) and not has_manifest and not args.force:
            raise LogToolError(f"{out} exists, is not empty and holds no trial manifest (use --force)")
        log = read_marker_log(args.log, args.channel)
        labels = read_labels_file(args.labels) if args.labels else None
        events = read_sim_events(args.log, args.labels_from_sim) if args.labels_from_sim else None
        ts, segments, skipped = log_to_trials(
            log, wrist=args.wrist, objects=args.objects, labels=labels, behaviour=args.behaviour, obj=args.obj,
            split=args.split, id_prefix=args.prefix or Path(args.log).stem, sim_events=events,
            speed_threshold=args.speed_threshold, min_rest_s=args.min_rest, min_motion_s=args.min_motion,
            pad_s=args.pad, min_visible_fraction=args.min_visible, rate_hz=args.rate, time_source=args.time)
        if has_manifest:
            ts = merge_into_existing(out, ts, replace=args.force)
        write_trials(out, ts)
    except (LogToolError, TrialFormatError) as exc:
        print(f"lcm_log_to_trials: {exc}", file=sys.stderr)
        return 2
    t0 = segments[0].t_start
    for tr, s in zip(ts.trials, segments):
        print(f"{tr.trial_id}: {s.t_start - t0:7.2f} .. {s.t_stop - t0:7.2f} s  label {tr.behaviour} {tr.object}")
    for s in skipped:
        print(f"skipped motion at {s.t_start - t0:7.2f} s: only {100 * s.visible_fraction:.0f} % of the wrist "
              f"frames observed")
    print(f"wrote {len(ts.trials)} trials ({ts.rate_hz:.4g} Hz) to {out}")
    return 0
