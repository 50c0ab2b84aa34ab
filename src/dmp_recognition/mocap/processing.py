"""Frame hygiene and calibration: :class:`~dmp_recognition.mocap.framing.RawFrame` (mm, device axes) ->
:class:`MarkerFrame` (metres, world frame, named markers). No transport and no LCM here.

Steps of :meth:`FrameProcessor.process`, in order:

1. **Repeats**: the relays poll faster than the tracker updates, so the same frame arrives several times. A
   frame bit-identical (ids and coordinates) to the last received one is a repeat and is not published. When
   the framing carries the tracker's time (ASCII time token) the time must be equal too, so a new tracker
   frame that happens to repeat every coordinate (e.g. all markers occluded) is still published; the Astrobee
   relay stamps its own poll time, so there only coordinates count (real markers jitter at the
   sub-millimetre level, so a new tracker sample practically never repeats exactly).
2. **Device time**: raw time * ``scale_s``; with ``wrap_period`` set, a backwards step of more than half a
   period is a wrap-around and is unwrapped (counted in ``time_wraps``). The time gate (:class:`TimeGate`)
   then drops, counted in ``time_rejections``, a frame whose device time is beyond ``MAX_ABS_DEVICE_TIME_S``
   or jumps implausibly: ahead of the host clock by more than ``max_jump_s`` since the last accepted frame,
   or back by more than ``max_jump_s``. ``confirm_frames`` consecutive frames consistent with each other
   re-anchor the gate on the new time base (a tracker restart; counted in ``time_resets``). The device time of
   a published frame is therefore always within bounds, and the arithmetic on it (drop counts, jump gate)
   never overflows.
3. **Half-updated frames**: a read during a tracker buffer update gives some markers new and some old. As in
   PTI's ``bufferUpdateCheck``, a marker whose coordinates equal those of the last published frame although it
   was updating (it changed in each of the last ``UPDATING_RUN`` published frames, as a jittering real marker
   does) is stale; a frame with stale markers is dropped (counted) and the completed frame that follows is
   published. A marker stale in two consecutive frames is frozen (not an update in progress) and stops counting
   as stale, so a marker that stops updating cannot block the stream; a marker that moved once and then holds
   perfectly still (only possible in noise-free simulation) is never "updating".
4. **Visibility**: a coordinate exactly 0 means not visible (``zero_is_invisible``).
5. **Units and calibration**: ``p_world = R (scale_to_m * p_mm) + t``.
6. **Names**: configured markers are listed first, in configuration order (absent ones with status MISSING),
   then unconfigured markers when ``publish_unconfigured``.
7. **Jump gate**: a position farther than ``max_speed_m_s * dt + margin_m`` from the marker's last accepted
   position is a reflection and is rejected (status JUMP_REJECTED); after ``max_consecutive_rejects``
   rejections in a row the new position is accepted (the marker really moved while we were rejecting).
8. **Drops** (:class:`DropCounter`): a step forward in device time of k periods at ``expected_rate_hz`` beyond the
   latest device time published counts k - 1 missing frames. A frame at an earlier device time (a late, reordered
   datagram; a stream that resumes behind after a reconnection) never counts a stretch again: it leaves the
   latest device time where it was, and when it falls in a gap counted before it takes its own frame off the
   count (each missing frame once). Counting from one published frame to the next instead counted every stretch
   the stream stepped back over twice.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from dmp_recognition.mocap.config import DriverConfig
from dmp_recognition.mocap.framing import RawFrame

STATUS_VISIBLE = 0
STATUS_OCCLUDED = 1
STATUS_MISSING = 2
STATUS_JUMP_REJECTED = 3
UPDATING_RUN = 2  # consecutive changes after which a marker counts as updating every frame
MAX_ABS_DEVICE_TIME_S = 1e11  # about 3000 years: a larger device time (s) is corrupt data, not a clock


@dataclass
class MarkerFrame:
    """A processed frame, as published on LCM (``dmp_recognition_lcm.marker_frame_t``).

    Parameters
    ----------
    utime : int
        Host receive time, microseconds since the Unix epoch.
    device_time : float
        Device time, seconds (unwrapped); NaN when the framing carries none.
    sequence : int
        Driver sequence number (0, 1, 2, ... per published frame).
    frame_id : str
        World frame name.
    tcm_id, led_id : array of int32, shape (M,)
    names : list of str, length M
        Configured names ("" for unconfigured markers).
    position : array, shape (M, 3)
        World positions in metres; NaN rows where not visible.
    visible : array of bool, shape (M,)
    status : array of int8, shape (M,)
        ``STATUS_*`` codes.
    """

    utime: int
    device_time: float
    sequence: int
    frame_id: str
    tcm_id: np.ndarray
    led_id: np.ndarray
    names: list
    position: np.ndarray
    visible: np.ndarray
    status: np.ndarray

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the marker called ``name``; raises KeyError if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no marker named {name!r} in frame (have {self.names})") from None

    def position_of(self, name: str) -> np.ndarray:
        """World position (m, shape (3,)) of marker ``name``; NaN when not visible."""
        return self.position[self.index(name)]


@dataclass
class ProcessingStats:
    """Counters of the processing stage (totals)."""

    frames_in: int = 0
    published: int = 0
    repeated: int = 0
    half_updated: int = 0
    dropped: int = 0
    jump_rejections: int = 0
    time_wraps: int = 0
    time_resets: int = 0
    time_rejections: int = 0


class DeviceClock:
    """Device time in seconds from raw timestamps, unwrapping a periodic wrap-around.

    Parameters
    ----------
    scale_s : float, optional (default: 1)
        Seconds per raw unit.
    wrap_period : float or None, optional (default: None)
        Period of the raw counter in raw units; None when it does not wrap.
    """

    def __init__(self, scale_s: float = 1.0, wrap_period: float | None = None) -> None:
        self.scale_s = float(scale_s)
        self.wrap_period = None if wrap_period is None else float(wrap_period)
        self.wraps = 0
        self.resets = 0
        self._last: float | None = None

    def _unwrap(self, raw: float) -> tuple:
        offset = 0
        wraps = self.wraps
        if self._last is not None and self.wrap_period is not None:
            half = 0.5 * self.wrap_period
            if raw < self._last - half:
                wraps += 1
            elif raw > self._last + half:  # a late frame from before the last wrap
                offset = -1
        period = self.wrap_period or 0.0
        return (raw + (wraps + offset) * period) * self.scale_s, wraps, offset

    def peek(self, raw: float) -> float:
        """Unwrapped device time (s) of ``raw`` without remembering it; NaN for a non-finite ``raw``."""
        if not math.isfinite(raw):
            return math.nan
        return self._unwrap(raw)[0]

    def commit(self, raw: float) -> None:
        """Remember ``raw`` as the latest raw time (counts a wrap-around or a reset it implies)."""
        if not math.isfinite(raw):
            return
        _, wraps, offset = self._unwrap(raw)
        if self._last is not None and self.wrap_period is None and raw < self._last:
            self.resets += 1
        self.wraps = wraps
        if offset == 0:
            self._last = raw

    def update(self, raw: float) -> float:
        """Unwrapped device time (s) of ``raw``, remembered; NaN stays NaN."""
        t = self.peek(raw)
        self.commit(raw)
        return t


class DropCounter:
    """Frames that never arrived, from device-time gaps at ``rate_hz`` (see step 8 of the module docstring).

    Parameters
    ----------
    rate_hz : float
        The device's frame rate (Hz).
    gaps_kept : int, optional (default: 64)
        Latest gaps remembered, so that a late frame falling in one is taken off the count.
    """

    def __init__(self, rate_hz: float, gaps_kept: int = 64) -> None:
        self.rate_hz = float(rate_hz)
        self.dropped = 0
        self.latest: float | None = None  # latest device time counted (s)
        self._gaps: deque = deque(maxlen=int(gaps_kept))  # [device time before the gap (s), frames, filled set]

    def new_time_base(self) -> None:
        """Forget the latest device time and the gaps (a tracker restart: its jump is no gap of lost frames)."""
        self.latest = None
        self._gaps.clear()

    def add(self, device_time_s: float) -> int:
        """Count the frame at ``device_time_s`` (s, finite); returns the change of :attr:`dropped`."""
        if self.latest is None:
            self.latest = device_time_s
            return 0
        step = device_time_s - self.latest
        if step >= 0:
            self.latest = device_time_s
            missing = int(round(step * self.rate_hz)) - 1
            if missing > 0:
                self._gaps.append((device_time_s - step, missing, set()))
                self.dropped += missing
                return missing
            return 0
        for start, missing, filled in reversed(self._gaps):  # late: does it fill a counted gap?
            j = int(round((device_time_s - start) * self.rate_hz))
            if 1 <= j <= missing and device_time_s > start:
                if j in filled:
                    return 0
                filled.add(j)
                self.dropped -= 1
                return -1
            if device_time_s > start:
                return 0
        return 0


class TimeGate:
    """Plausibility of device times (s) against the host clock (s); see step 2 of the module docstring.

    Parameters
    ----------
    max_jump_s : float, optional (default: 5)
        Largest lead of the device clock over the host clock, and largest backward step, between two
        accepted frames, seconds.
    confirm_frames : int, optional (default: 3)
        Consecutive mutually consistent rejected frames that re-anchor the gate on a new time base.
    enabled : bool, optional (default: True)
        False: only the absolute bound ``MAX_ABS_DEVICE_TIME_S`` applies.
    """

    ACCEPT, REJECT, RESET = "accept", "reject", "reset"

    def __init__(self, max_jump_s: float = 5.0, confirm_frames: int = 3, enabled: bool = True) -> None:
        self.max_jump_s = float(max_jump_s)
        self.confirm_frames = int(confirm_frames)
        self.enabled = bool(enabled)
        self._last: tuple | None = None  # (device s, host s) of the last accepted frame
        self._candidates: list = []  # consecutive rejected frames consistent with each other

    def _plausible(self, prev: tuple, device_s: float, host_s: float) -> bool:
        d_dev = device_s - prev[0]
        return -self.max_jump_s <= d_dev <= max(host_s - prev[1], 0.0) + self.max_jump_s

    def check(self, device_s: float, host_s: float) -> str:
        """``ACCEPT``, ``REJECT`` or ``RESET`` (accepted on a new time base) for a frame at ``device_s``."""
        if not abs(device_s) <= MAX_ABS_DEVICE_TIME_S or not math.isfinite(host_s):
            return self.REJECT
        verdict = self.ACCEPT
        if self.enabled and self._last is not None and not self._plausible(self._last, device_s, host_s):
            if self._candidates and self._plausible(self._candidates[-1], device_s, host_s):
                self._candidates.append((device_s, host_s))
            else:
                self._candidates = [(device_s, host_s)]
            if len(self._candidates) < self.confirm_frames:
                return self.REJECT
            verdict = self.RESET
        self._candidates = []
        self._last = (device_s, host_s)
        return verdict


class _Gate:
    """Jump-gate state per marker slot, as arrays (vectorised check of a whole frame)."""

    def __init__(self) -> None:
        self.pos = np.zeros((0, 3))
        self.time = np.zeros(0)
        self.rejects = np.zeros(0, dtype=np.int64)
        self.known = np.zeros(0, dtype=bool)

    def ensure(self, n: int) -> None:
        k = self.known.shape[0]
        if n > k:
            self.pos = np.vstack([self.pos, np.zeros((n - k, 3))])
            self.time = np.concatenate([self.time, np.zeros(n - k)])
            self.rejects = np.concatenate([self.rejects, np.zeros(n - k, dtype=np.int64)])
            self.known = np.concatenate([self.known, np.zeros(n - k, dtype=bool)])


@dataclass
class _Layout:
    """How the markers of a device frame (one id list) map onto the published marker list."""

    keys: list
    src: np.ndarray  # (m,) index into the raw frame per output row, -1: missing
    present: np.ndarray  # (m,) bool
    idx: np.ndarray  # raw indices of the present rows
    rows: np.ndarray  # output rows that are present
    tcm: np.ndarray
    led: np.ndarray
    names: list
    slots: np.ndarray  # jump-gate slot per output row


@dataclass
class _Reference:
    ids: bytes
    keys: list
    xyz: np.ndarray
    visible: np.ndarray
    change_run: np.ndarray


_LAYOUT_CACHE_LIMIT = 64
_RATE_STEPS = 64
_UNCONFIGURED_IDS_KEPT = 64


class FrameProcessor:
    """The processing stage between the framing layer and the LCM publisher.

    Parameters
    ----------
    config : DriverConfig
        Markers, units, calibration, hygiene and expected rate are used.
    """

    def __init__(self, config: DriverConfig) -> None:
        self.config = config
        self.hygiene = config.hygiene
        self.stats = ProcessingStats()
        self.clock = DeviceClock(config.framing.time_scale_s, config.framing.time_wrap_period)
        h = config.hygiene
        self.time_gate = TimeGate(h.time_max_jump_s, h.time_confirm_frames, h.time_gate)
        self._configured = list(config.markers)
        self._configured_index = {m.key: i for i, m in enumerate(self._configured)}
        self._R_T = config.calibration.rotation.T.copy() * float(config.scale_to_m)
        self._t = config.calibration.translation.copy()
        self._frame_id = config.calibration.frame_id
        self._sequence = 0
        self._last_received: RawFrame | None = None
        self._ref: _Reference | None = None
        self._pending_stale: set = set()
        self._gate = _Gate()
        self._gate.ensure(len(self._configured))
        self._extra_slots: dict = {}
        self._layouts: dict = {}
        self._last_pub_time: float | None = None
        self.drops = DropCounter(config.expected_rate_hz)
        self._time_in_repeats = config.framing.carries_tracker_time
        self._steps: deque = deque(maxlen=_RATE_STEPS)
        self.marker_present = np.zeros(len(self._configured), dtype=np.int64)  # frames listing each marker
        self.marker_visible = np.zeros(len(self._configured), dtype=np.int64)  # frames where it was visible
        self.unconfigured_ids: dict = {}  # (tcm, led) -> None, insertion-ordered, bounded

    @property
    def device_rate_hz(self) -> float:
        """The device's frame rate (Hz) from the median device-time step between published frames; NaN if
        unknown (no device time, or fewer than 8 steps)."""
        if len(self._steps) < 8:
            return math.nan
        return 1.0 / float(np.median(self._steps))

    # -- helpers --------------------------------------------------------------------------------------------
    def _identical(self, a: RawFrame, b: RawFrame) -> bool:
        if a.signature is not None and b.signature is not None:
            return a.signature == b.signature
        if self._time_in_repeats and not (a.device_time == b.device_time):
            return False
        return a.ids == b.ids and np.array_equal(a.xyz_mm, b.xyz_mm)

    @staticmethod
    def _aligned_reference(ref: _Reference, raw: RawFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference coordinates (mm), visibility and change runs aligned with ``raw``'s markers."""
        if ref.ids == raw.ids:
            return ref.xyz, ref.visible, ref.change_run
        n = raw.n_markers
        xyz = np.zeros((n, 3))
        vis = np.zeros(n, dtype=bool)
        run = np.zeros(n, dtype=np.int64)
        where = {k: i for i, k in enumerate(ref.keys)}
        for i, k in enumerate(raw.keys()):
            j = where.get(k)
            if j is not None:
                xyz[i], vis[i], run[i] = ref.xyz[j], ref.visible[j], ref.change_run[j]
        return xyz, vis, run

    def _layout(self, raw: RawFrame) -> _Layout:
        lay = self._layouts.get(raw.ids)
        if lay is not None:
            return lay
        keys = raw.keys()
        n_conf = len(self._configured)
        order = np.full(n_conf, -1, dtype=np.int64)
        extra = []
        for i, k in enumerate(keys):
            j = self._configured_index.get(k)
            if j is not None:
                order[j] = i
            else:
                if len(self.unconfigured_ids) < _UNCONFIGURED_IDS_KEPT:
                    self.unconfigured_ids.setdefault(k, None)
                if self.config.publish_unconfigured:
                    extra.append(i)
        src = np.concatenate([order, np.asarray(extra, dtype=np.int64)])
        tcm = np.array([m.tcm for m in self._configured] + [int(raw.tcm_id[i]) for i in extra], dtype=np.int32)
        led = np.array([m.led for m in self._configured] + [int(raw.led_id[i]) for i in extra], dtype=np.int32)
        slots = list(range(n_conf))
        for i in extra:
            slot = self._extra_slots.setdefault(keys[i], n_conf + len(self._extra_slots))
            slots.append(slot)
        self._gate.ensure(n_conf + len(self._extra_slots))
        present = src >= 0
        lay = _Layout(
            keys=keys,
            src=src,
            present=present,
            idx=src[present],
            rows=np.flatnonzero(present),
            tcm=tcm,
            led=led,
            names=[m.name for m in self._configured] + [""] * len(extra),
            slots=np.asarray(slots, dtype=np.int64),
        )
        if len(self._layouts) >= _LAYOUT_CACHE_LIMIT:
            self._layouts.clear()
        self._layouts[raw.ids] = lay
        return lay

    def reset_stream(self) -> None:
        """Forget the repeat / half-update references (after a reconnection); keeps the jump gate and clock."""
        self._last_received = None
        self._pending_stale = set()

    def _device_time(self, raw_time: float, host_time_s: float) -> float | None:
        """Unwrapped device time (s; NaN when the framing carries none), or None when the time gate rejects it."""
        device_time = self.clock.peek(raw_time)
        if math.isnan(device_time) and not math.isfinite(raw_time):
            return device_time
        verdict = self.time_gate.check(device_time, host_time_s)
        if verdict == TimeGate.REJECT:
            return None
        resets = self.clock.resets
        self.clock.commit(raw_time)
        if verdict == TimeGate.RESET:
            self._last_pub_time = None  # a new time base: the jump is no gap of lost frames
            self.drops.new_time_base()
            self._gate.known[:] = False  # jump-gate times are on the old base
            self.stats.time_resets += 1
        else:
            self.stats.time_resets += self.clock.resets - resets
        self.stats.time_wraps = self.clock.wraps
        return device_time

    # -- main -----------------------------------------------------------------------------------------------
    def process(self, raw: RawFrame, host_time_s: float) -> MarkerFrame | None:
        """Process one device frame received at ``host_time_s`` (Unix seconds); None if not to be published."""
        st = self.stats
        st.frames_in += 1
        h = self.hygiene
        if h.drop_repeats and self._last_received is not None and self._identical(raw, self._last_received):
            st.repeated += 1
            return None
        self._last_received = raw
        device_time = self._device_time(raw.device_time, host_time_s)
        if device_time is None:
            st.time_rejections += 1
            return None
        visible = raw.visible if h.zero_is_invisible else np.ones(raw.n_markers, dtype=bool)

        # half-updated frames (against the last published frame)
        ref = self._ref
        if ref is not None:
            ref_xyz, ref_vis, ref_run = self._aligned_reference(ref, raw)
            same = visible & ref_vis & (raw.xyz_mm == ref_xyz).all(axis=1)
            if h.half_updated == "drop":
                stale = same & (ref_run >= UPDATING_RUN)
                if stale.any():
                    keys = raw.keys()
                    stale_keys = {keys[i] for i in np.flatnonzero(stale)} - self._pending_stale
                    if stale_keys:  # markers stale twice in a row are frozen, not being updated
                        self._pending_stale = stale_keys
                        st.half_updated += 1
                        return None
            # consecutive published frames in which each marker was visible and changed
            run = np.where(visible & ref_vis & ~same, np.minimum(ref_run + 1, UPDATING_RUN), 0)
        else:
            run = np.zeros(raw.n_markers, dtype=np.int64)
        self._pending_stale = set()
        self._ref = _Reference(ids=raw.ids, keys=raw.keys(), xyz=raw.xyz_mm, visible=visible, change_run=run)
        return self._publishable(raw, visible, device_time, host_time_s)

    def _publishable(self, raw: RawFrame, visible: np.ndarray, device_time: float, host_time_s: float) -> MarkerFrame:
        st = self.stats
        lay = self._layout(raw)
        m = lay.src.shape[0]
        pos = np.full((m, 3), np.nan)
        status = np.full(m, STATUS_MISSING, dtype=np.int8)
        vis_src = visible[lay.idx]
        status[lay.rows] = np.where(vis_src, STATUS_VISIBLE, STATUS_OCCLUDED)
        shown = lay.idx[vis_src]
        pos[lay.rows[vis_src]] = raw.xyz_mm[shown] @ self._R_T + self._t
        t_gate = device_time if math.isfinite(device_time) else host_time_s
        if self.hygiene.jump_gate:
            self._jump_gate(lay.slots, pos, status, t_gate)
        if math.isfinite(device_time):
            if self._last_pub_time is not None:
                step = device_time - self._last_pub_time
                if step > 0:
                    self._steps.append(step)
            self._last_pub_time = device_time
            st.dropped += self.drops.add(device_time)
        n_conf = self.marker_present.shape[0]
        if n_conf:
            self.marker_present += lay.present[:n_conf]
            self.marker_visible += status[:n_conf] == STATUS_VISIBLE
        frame = MarkerFrame(
            utime=int(round(host_time_s * 1e6)),
            device_time=device_time,
            sequence=self._sequence,
            frame_id=self._frame_id,
            tcm_id=lay.tcm,
            led_id=lay.led,
            names=lay.names,
            position=pos,
            visible=status == STATUS_VISIBLE,
            status=status,
        )
        self._sequence += 1
        st.published += 1
        return frame

    def _jump_gate(self, slots: np.ndarray, pos: np.ndarray, status: np.ndarray, t_now: float) -> None:
        h, g = self.hygiene, self._gate
        vis = status == STATUS_VISIBLE
        if not vis.any():
            return
        rows = np.flatnonzero(vis)
        sl = slots[rows]
        p = pos[rows]
        dist = np.sqrt(((p - g.pos[sl]) ** 2).sum(axis=1))
        limit = h.max_speed_m_s * np.maximum(t_now - g.time[sl], 0.0) + h.jump_margin_m
        reject = g.known[sl] & (dist > limit) & (g.rejects[sl] < h.max_consecutive_rejects)
        if reject.any():
            bad = rows[reject]
            status[bad] = STATUS_JUMP_REJECTED
            pos[bad] = np.nan
            g.rejects[sl[reject]] += 1
            self.stats.jump_rejections += int(reject.sum())
        ok = ~reject
        acc = sl[ok]
        g.pos[acc] = p[ok]
        g.time[acc] = t_now
        g.rejects[acc] = 0
        g.known[acc] = True
