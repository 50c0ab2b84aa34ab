"""Helpers shared by the recognizer's tests, rostest nodes and benchmarks (not used by the node itself).

- :func:`stream_frames`: trials laid out as a VZ4000 stream would carry them (rest, trial, rest with the wrist
  hidden while the actor returns, next trial) as ``marker_frame_t`` messages;
- :func:`offline_decisions`: the node's episode rules run offline on decoded frames through
  :class:`~dmp_recognition.recognition.episodes.EpisodeRunner` (an independent re-implementation of the rules of
  :mod:`dmp_recognition.ros.recognizer_pipeline`, used to predict the node's decisions);
- :class:`RosMaster`: a ``rosmaster --core`` on a free port for benchmarks that are not run by rostest.
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from dataclasses import dataclass

import numpy as np

from dmp_recognition.local_ports import free_port

MARKER_IDS = {"wrist": (1, 1), "LO": (1, 2), "RO": (1, 3)}  # config/vz4000.yaml


def frame_message(
    sequence: int, utime: int, device_time: float, markers: dict, frame_id: str = "world", ids: dict | None = None
):
    """``marker_frame_t`` with the named markers (name -> position (3,) m; NaN = not visible)."""
    from dmp_recognition_lcm import marker_frame_t

    ids = ids or MARKER_IDS
    msg = marker_frame_t()
    msg.utime, msg.device_time, msg.sequence, msg.frame_id = int(utime), float(device_time), int(sequence), frame_id
    names = list(markers)
    msg.num_markers = len(names)
    msg.tcm_id = [ids.get(n, (9, 9))[0] for n in names]
    msg.led_id = [ids.get(n, (9, 9 + k))[1] for k, n in enumerate(names)]
    msg.name = names
    pos = [np.asarray(markers[n], dtype=float) for n in names]
    vis = [bool(np.all(np.isfinite(p))) for p in pos]
    msg.position = [[float(v) for v in p] if ok else [math.nan] * 3 for p, ok in zip(pos, vis)]
    msg.visible = vis
    msg.status = [marker_frame_t.STATUS_VISIBLE if ok else marker_frame_t.STATUS_OCCLUDED for ok in vis]
    return msg


@dataclass
class StreamFrame:
    """One frame of :func:`stream_frames`: device time (s), markers (name -> (3,) m), trial index or None."""

    device_time: float
    markers: dict
    trial_index: int | None


def stream_frames(
    trials, rate_hz: float = 30.0, rest_s: float = 1.0, transition_s: float = 0.2, wrist: str = "wrist"
) -> list:
    """Trials one after another as a live stream: half a rest before the first, then between trials the last
    pose held, the wrist hidden for ``transition_s`` and the next start pose held (``rest_s`` in all), half a
    rest after the last (the layout of the VZ4000 simulator). Trials must be sampled at ``rate_hz``."""
    rows: list = []  # (markers, trial index or None)
    hold = int(round(0.5 * (rest_s - transition_s) * rate_hz))
    hide = int(round(transition_s * rate_hz))
    lead = int(round(0.5 * rest_s * rate_hz))

    def markers(tr, k, hidden=False):
        m = {wrist: np.full(3, np.nan) if hidden else np.asarray(tr.hand[k], dtype=float)}
        m.update({o: np.asarray(tr.object_position(o, k), dtype=float) for o in tr.objects})
        return m

    for i, tr in enumerate(trials):
        if i == 0:
            rows += [(markers(tr, 0), None)] * lead
        else:
            prev = trials[i - 1]
            last = prev.t.shape[0] - 1
            rows += [(markers(prev, last), None)] * hold
            rows += [(markers(tr, 0, hidden=True), None)] * hide
            rows += [(markers(tr, 0), None)] * hold
        rows += [(markers(tr, k), i) for k in range(tr.t.shape[0])]
    if trials:
        last = trials[-1]
        rows += [(markers(last, last.t.shape[0] - 1), None)] * lead
    return [StreamFrame(device_time=k / rate_hz, markers=m, trial_index=i) for k, (m, i) in enumerate(rows)]


def offline_decisions(frames, library, factory, **kw) -> list:
    """Decisions the node makes on ``frames`` (sequence of ``(t, {marker name: (3,) or NaN})`` in time order,
    all valid), predicted offline with ``EpisodeRunner``; keyword arguments as :func:`offline_episodes`.

    Returns a list of ``(episode, t of the deciding frame, behaviour, object)``.
    """
    return offline_episodes(frames, library, factory, **kw)[0]


def offline_episodes(
    frames,
    library,
    factory,
    mode: str = "paper",
    threshold: float = 1.9,
    rollout_rate_hz: float = 30.0,
    rollout_horizon: float = 1.0,
    speed_threshold: float = 0.05,
    confirm_frames: int = 3,
    rest_duration: float = 0.3,
    velocity_window: int = 5,
    max_episode_duration: float = 5.0,
    track_loss_reset: float | None = 0.15,
    wrist: str = "wrist",
    objects: dict | None = None,
    mode_params: dict | None = None,
) -> tuple:
    """What the node does on ``frames``, predicted offline with ``EpisodeRunner`` (see
    :func:`offline_decisions`): ``(decisions, ended_rejected)``, the second the episode numbers that ended
    rejected (rest check)."""
    from dmp_recognition.recognition.episodes import IDLE, EpisodeRunner, MotionSegmenter

    objects = objects or {"LO": "LO", "RO": "RO"}
    rec = factory(
        mode,
        library,
        threshold=threshold,
        rate_hz=rollout_rate_hz,
        rollout_horizon=rollout_horizon,
        mode_params=mode_params,
    )
    runner = EpisodeRunner(
        rec, MotionSegmenter(speed_threshold, confirm_frames, rest_duration, velocity_window), max_episode_duration
    )
    held: dict = {}
    last_visible = None
    out, rejected = [], []
    for t, markers in frames:
        hand = np.asarray(markers.get(wrist, np.full(3, np.nan)), dtype=float)
        for obj, marker in objects.items():
            p = markers.get(marker)
            if p is not None and np.all(np.isfinite(p)):
                held[obj] = np.asarray(p, dtype=float)
        if np.all(np.isfinite(hand)):
            if (
                track_loss_reset is not None
                and last_visible is not None
                and t - last_visible > track_loss_reset
                and runner.phase == IDLE
            ):
                runner.reset()
            last_visible = t
        upd = runner.push(t, hand, dict(held))
        if upd.new_decision is not None:
            d = upd.new_decision
            out.append((upd.episode, d.t, d.behaviour, d.object))
        if upd.ended_rejected:
            rejected.append(upd.episode)
    return out, rejected


class RosMaster:
    """``rosmaster --core`` on a free TCP port (sets ``ROS_MASTER_URI`` in this process while it runs).

    Parameters
    ----------
    timeout_s : float, optional (default: 10)
        Seconds to wait for the master to answer.
    """

    def __init__(self, timeout_s: float = 10.0) -> None:
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}/"
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen | None = None
        self._old_uri = os.environ.get("ROS_MASTER_URI")

    def __enter__(self) -> RosMaster:
        self.proc = subprocess.Popen(
            ["rosmaster", "--core", "-p", str(self.port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        os.environ["ROS_MASTER_URI"] = self.uri
        import xmlrpc.client

        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                xmlrpc.client.ServerProxy(self.uri).getPid("/bench")
                break
            except OSError:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    self.__exit__()
                    raise RuntimeError(f"rosmaster did not start on port {self.port}") from None
                time.sleep(0.1)
        print(f"[bench] ROS master at {self.uri}", flush=True)
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if self._old_uri is None:
            os.environ.pop("ROS_MASTER_URI", None)
        else:
            os.environ["ROS_MASTER_URI"] = self._old_uri
