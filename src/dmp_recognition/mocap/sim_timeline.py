"""Timeline of the VZ4000 device simulator: which world positions (m) it streams, frame by frame.

A rest of ``rest_s / 2`` holding the first pose, then the trials one after another; between two trials the last
pose is held, the wrist is hidden for ``transition_s`` (it "leaves the volume" while the actor returns to the
start) and the next start pose is held, ``rest_s`` in all; a final rest of ``rest_s / 2``. Frames are sampled at
``rate_hz`` by linear interpolation of each trial. No sockets, no randomness, no clock here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialSet
from dmp_recognition.mocap.config import DriverConfig
from dmp_recognition.mocap.errors import ConfigError, SimulatorError


@dataclass
class TimelineFrame:
    """One frame of the timeline: world positions (M, 3) in metres (NaN rows: not visible), and whether it is
    the first / last frame of trial ``trial_index`` (None between trials) of ``num_frames`` frames."""

    world: np.ndarray
    trial_index: int | None
    first: bool = False
    last: bool = False
    num_frames: int = 0


def resample_trial(trial: Trial, rate_hz: float, marker_order: Sequence[str]) -> np.ndarray:
    """World positions (m) of the trial sampled at ``rate_hz`` from its first time: shape (n, M, 3).

    ``marker_order[0]`` is the hand, the others object names. A sample whose neighbouring trial samples are
    not both visible is NaN.
    """
    t = trial.t
    n = int(math.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    tt = t[0] + np.arange(n) / rate_hz
    series = [trial.hand] + [np.broadcast_to(trial.objects[name], trial.hand.shape) for name in marker_order[1:]]
    out = np.empty((n, len(series), 3))
    exact = n == t.shape[0] and np.allclose(tt, t, atol=1e-9)
    for j, x in enumerate(series):
        if exact:
            out[:, j] = x
            continue
        for d in range(3):
            out[:, j, d] = np.interp(tt, t, x[:, d])
        if np.isnan(x).any():
            bad = np.isnan(x).any(axis=1)
            hi = np.clip(np.searchsorted(t, tt, side="left"), 0, t.shape[0] - 1)
            lo = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.shape[0] - 1)
            out[bad[hi] | bad[lo], j] = np.nan
    return out


def checked_trials(trials) -> tuple[list, float | None]:
    """``(list of Trial, the set's rate in Hz or None)``; raises :class:`SimulatorError` for an empty list, a
    trial that is not 3-D or an empty trial."""
    set_rate = None
    if isinstance(trials, TrialSet):
        set_rate = trials.rate_hz
        trials = trials.trials
    trials = list(trials)
    if not trials:
        raise SimulatorError("no trials to stream")
    for tr in trials:
        if tr.dim != 3:
            raise SimulatorError(f"trial {tr.trial_id} is {tr.dim}-D; the VZ4000 simulator needs 3-D trials")
        if tr.t.shape[0] < 1:
            raise SimulatorError(f"trial {tr.trial_id} is empty")
    return trials, set_rate


def stream_rate(trials: list, option_hz: float | None, set_hz: float | None) -> float:
    """Frame rate (Hz): the option, else the trial set's, else the first trial's median sample rate (30 Hz for
    a single sample)."""
    rate = option_hz or set_hz
    if rate is None:
        dts = np.diff(trials[0].t)
        rate = 1.0 / float(np.median(dts)) if dts.size else 30.0
    return float(rate)


def markers_for(config: DriverConfig, trials: Sequence[Trial]) -> list:
    """Marker specs streamed: the configured wrist first, then one configured marker per trial object name."""
    try:
        wrist = config.wrist
    except ConfigError as exc:
        raise SimulatorError(str(exc)) from exc
    names: list = []
    for tr in trials:
        names.extend(n for n in tr.objects if n not in names)
    specs = [wrist]
    for name in names:
        try:
            specs.append(config.marker_by_name(name))
        except ConfigError:
            raise SimulatorError(
                f"trial object {name!r} has no configured marker; configured: {[m.name for m in config.markers]}"
            ) from None
    for tr in trials:
        missing = [n for n in names if n not in tr.objects]
        if missing:
            raise SimulatorError(f"trial {tr.trial_id} lacks objects {missing} that other trials have")
    return specs


class Timeline:
    """The frames streamed for ``trials`` (see the module docstring).

    Parameters
    ----------
    trials : list of Trial
    marker_names : list of str
        Hand first, then object names (the order of the streamed markers).
    rate_hz : float
        Frame rate, Hz.
    rest_s, transition_s : float
        Rest between trials and the part of it with the wrist hidden, seconds.
    loop : bool
        Start again after the last trial (until ``stopped()`` returns True).
    device_time_start : float, optional (default: 0)
        Device time of frame 0, seconds.
    device_time_wrap : float or None, optional
        Device time is sent modulo this period, seconds.
    stopped : callable, optional
        ``stopped() -> bool`` ends a looping timeline after the current pass.
    """

    def __init__(
        self,
        trials: list,
        marker_names: list,
        rate_hz: float,
        rest_s: float,
        transition_s: float,
        loop: bool,
        device_time_start: float = 0.0,
        device_time_wrap: float | None = None,
        stopped: Callable[[], bool] = lambda: False,
    ) -> None:
        if not trials:
            raise SimulatorError("no trials to stream")
        self.trials, self.marker_names, self.rate_hz = trials, marker_names, float(rate_hz)
        self.rest_s, self.transition_s, self.loop = float(rest_s), float(transition_s), bool(loop)
        self.device_time_start, self.device_time_wrap = float(device_time_start), device_time_wrap
        self._stopped = stopped

    def device_time(self, k: int) -> float:
        """Device time (s) of frame ``k``."""
        t = self.device_time_start + k / self.rate_hz
        if self.device_time_wrap:
            t = math.fmod(t, self.device_time_wrap)
        return t

    def _between(self, prev_last: np.ndarray | None, first: np.ndarray) -> Iterator[TimelineFrame]:
        rate = self.rate_hz
        if prev_last is None:
            for _ in range(int(round(0.5 * self.rest_s * rate))):
                yield TimelineFrame(first, None)
            return
        hold = int(round(0.5 * (self.rest_s - self.transition_s) * rate))
        for _ in range(hold):
            yield TimelineFrame(prev_last, None)
        hidden = first.copy()
        hidden[0] = np.nan
        for _ in range(int(round(self.transition_s * rate))):
            yield TimelineFrame(hidden, None)
        for _ in range(hold):
            yield TimelineFrame(first, None)

    def frames(self, one_pass: bool = False) -> Iterator[TimelineFrame]:
        """The frames in order (one pass over the trials when ``one_pass`` or not looping)."""
        prev_last: np.ndarray | None = None
        while True:
            for i, tr in enumerate(self.trials):
                frames = resample_trial(tr, self.rate_hz, self.marker_names)
                yield from self._between(prev_last, frames[0])
                n = frames.shape[0]
                for k in range(n):
                    yield TimelineFrame(frames[k], i, first=k == 0, last=k == n - 1, num_frames=n)
                prev_last = frames[-1]
            if one_pass or not self.loop or self._stopped():
                break
        assert prev_last is not None  # the constructor refuses an empty timeline
        for _ in range(int(round(0.5 * self.rest_s * self.rate_hz))):
            yield TimelineFrame(prev_last, None)
