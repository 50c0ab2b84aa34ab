"""VZ4000 relay framings: bytes in, :class:`RawFrame` out. No transport, no LCM, no configuration files.

Two public relays of the VZ4000 / VZSoft ``VzGetDat`` data exist (see ``docs/vz4000.md``):

``astrobee``  (NASA Astrobee ``tools/visualeyez``)
    One UDP datagram per poll: float64 values in the sender's byte order (little-endian on x86),
    ``[t, (tcm_id, led_id, x, y, z) * n]``, i.e. ``8 * (1 + 5 n)`` bytes with ``n <= 512``. ``t`` is the relay
    host's Unix time in seconds; coordinates are mm. A datagram whose size is not ``8 + 40 n`` is malformed.

``ascii``  (Khalifa University ``visualeyez_tracker``; also carried over a serial line)
    Newline-terminated lines of whitespace-separated tokens: one extra token plus groups
    ``marker_id x y z`` (mm), so a valid line has ``1 + 4 n`` tokens. The extra token is a device time in
    seconds (``extra_token="time_leading"``, the default, or ``"time_trailing"``) or is ignored
    (``"ignore_leading"`` / ``"ignore_trailing"``; the KU client itself reads the groups from the first token
    and ignores the last one). Marker ids are ``Channel<N>`` (KU; mapped to TCM ``channel_tcm``, LED ``N``)
    or ``<tcm>:<led>``.

In both framings a coordinate exactly 0 marks the marker as not visible (occluded, or a wireless marker with
a flat battery). Parsers never raise out of :meth:`feed` / :meth:`feed_datagram`: bad input is counted in
:class:`FramingStats`, skipped, and parsing resynchronises at the next newline (ASCII) or datagram. A parsed
frame never contains non-finite coordinates, coordinates beyond ``max_abs_mm``, out-of-range ids or duplicate
(TCM, LED) pairs. The stream buffer is bounded by ``max_line_bytes``: garbage without newlines is discarded,
not accumulated.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition.mocap.errors import FramingError

ASTROBEE_MAX_MARKERS = 512
ASTROBEE_HEADER_BYTES = 8
ASTROBEE_MARKER_BYTES = 40
DEFAULT_MAX_ABS_MM = 100_000.0  # 100 m: anything larger is corrupt data, not a marker in the capture volume
DEFAULT_MAX_LINE_BYTES = 65_536  # 512 markers of ~40 characters fit with a wide margin
MAX_ID = 65_535
EXTRA_TOKEN_MODES = ("time_leading", "time_trailing", "ignore_leading", "ignore_trailing")
ID_STYLES = ("channel", "pair")
_ID_CACHE_LIMIT = 4096
_CHANNEL_RE = re.compile(rb"^Channel(\d{1,5})$")
_PAIR_RE = re.compile(rb"^(\d{1,5}):(\d{1,5})$")


@dataclass
class RawFrame:
    """One device frame as the relay sent it (device axes, device units).

    Parameters
    ----------
    device_time : float
        Device / relay timestamp in the framing's raw units (seconds for both known relays); NaN when the
        framing carries none.
    tcm_id, led_id : array of int32, shape (N,)
        Marker identity: the (TCM id, LED id) pair.
    xyz_mm : array of float64, shape (N, 3)
        Coordinates in millimetres in the tracker's frame, finite; zeros where the device reported none.
    visible : array of bool, shape (N,)
        False where the device reported a coordinate equal to 0.
    signature : bytes or None
        The frame's content as sent (ids and coordinates, plus the time when it is tracker time): two frames
        with equal signatures are the same tracker frame read twice. None when unknown.
    """

    device_time: float
    tcm_id: np.ndarray
    led_id: np.ndarray
    xyz_mm: np.ndarray
    visible: np.ndarray
    signature: bytes | None = None

    @property
    def ids(self) -> bytes:
        """The marker identities as bytes (equal for frames listing the same markers in the same order)."""
        key = self.__dict__.get("_ids")
        if key is None:
            key = self.tcm_id.astype(np.int32).tobytes() + b"|" + self.led_id.astype(np.int32).tobytes()
            self.__dict__["_ids"] = key
        return key

    @property
    def n_markers(self) -> int:
        """Number of markers N in the frame."""
        return int(self.tcm_id.shape[0])

    def keys(self) -> list:
        """(tcm_id, led_id) pairs of the markers, in frame order."""
        return list(zip(self.tcm_id.tolist(), self.led_id.tolist()))


@dataclass
class FramingStats:
    """Counters of one parser (totals since creation)."""

    frames: int = 0
    errors: int = 0
    bytes_discarded: int = 0
    last_error: str = ""
    error_kinds: dict = field(default_factory=dict)

    def count_error(self, exc: FramingError, n_bytes: int) -> None:
        """Record one rejected line / datagram of ``n_bytes`` bytes."""
        self.errors += 1
        self.bytes_discarded += n_bytes
        self.last_error = str(exc)
        self.error_kinds[exc.kind] = self.error_kinds.get(exc.kind, 0) + 1


def _error(kind: str, message: str) -> FramingError:
    return FramingError(message, kind)


_SMALL = 32  # frames up to this many markers are validated in plain Python (numpy overhead dominates)


def _make_frame(
    device_time: float,
    tcm: np.ndarray,
    led: np.ndarray,
    xyz: np.ndarray,
    max_abs_mm: float,
    signature: bytes | None = None,
) -> RawFrame:
    """Validate decoded arrays and build the frame (large frames)."""
    n = tcm.shape[0]
    if n:
        if not np.isfinite(xyz).all():
            raise _error("non_finite", "non-finite coordinate")
        if max(xyz.max(), -xyz.min()) > max_abs_mm:
            raise _error("out_of_range", f"coordinate beyond {max_abs_mm:g} mm")
    if n > 1 and np.unique(tcm.astype(np.int64) * (MAX_ID + 1) + led).shape[0] != n:
        raise _error("duplicate_marker", "duplicate (tcm, led) pair in one frame")
    visible = ~(xyz == 0.0).any(axis=1)
    return RawFrame(device_time=device_time, tcm_id=tcm, led_id=led, xyz_mm=xyz, visible=visible, signature=signature)


def _make_frame_small(
    device_time: float, keys: list, coords: list, max_abs_mm: float, signature: bytes | None
) -> RawFrame:
    """Validate decoded Python values and build the frame; ``coords`` is x0, y0, z0, x1, ... (mm)."""
    lo = -max_abs_mm
    for v in coords:
        if not lo <= v <= max_abs_mm:  # also false for NaN
            if not math.isfinite(v):
                raise _error("non_finite", "non-finite coordinate")
            raise _error("out_of_range", f"coordinate beyond {max_abs_mm:g} mm")
    n = len(keys)
    if n > 1 and len(set(keys)) != n:
        raise _error("duplicate_marker", "duplicate (tcm, led) pair in one frame")
    ids = np.array(keys, dtype=np.int32).reshape(n, 2)
    xyz = np.array(coords, dtype=np.float64).reshape(n, 3)
    visible = np.array(
        [coords[i] != 0.0 and coords[i + 1] != 0.0 and coords[i + 2] != 0.0 for i in range(0, 3 * n, 3)], dtype=bool
    )
    return RawFrame(
        device_time=device_time,
        tcm_id=ids[:, 0].copy(),
        led_id=ids[:, 1].copy(),
        xyz_mm=xyz,
        visible=visible,
        signature=signature,
    )


class AstrobeeFraming:
    """Parser / encoder of the Astrobee relay's float64 UDP datagrams.

    Parameters
    ----------
    byte_order : {"little", "big"}, optional (default: "little")
        Byte order of the sender (``pnet(..., 'native')`` on x86 is little-endian).
    max_markers : int, optional (default: 512)
        Largest marker count accepted (the relay's ``mmax``).
    max_abs_mm : float, optional (default: 100000)
        Coordinates with a larger magnitude (mm) make the datagram invalid.
    """

    name = "astrobee"
    datagram_only = True

    def __init__(
        self,
        byte_order: str = "little",
        max_markers: int = ASTROBEE_MAX_MARKERS,
        max_abs_mm: float = DEFAULT_MAX_ABS_MM,
    ) -> None:
        if byte_order not in ("little", "big"):
            raise ValueError(f"byte_order must be 'little' or 'big', got {byte_order!r}")
        if not 0 < int(max_markers) <= ASTROBEE_MAX_MARKERS:
            raise ValueError(f"max_markers must be in 1..{ASTROBEE_MAX_MARKERS}, got {max_markers}")
        self.byte_order = byte_order
        self.max_markers = int(max_markers)
        self.max_abs_mm = float(max_abs_mm)
        self._dtype = np.dtype("<f8" if byte_order == "little" else ">f8")
        self._native = self._dtype == np.dtype(np.float64)
        self._struct_order = "<" if byte_order == "little" else ">"
        self.stats = FramingStats()

    def parse(self, data: bytes) -> RawFrame:
        """Decode one datagram; raises :class:`FramingError` (with ``kind``) when it is malformed."""
        size = len(data)
        if size < ASTROBEE_HEADER_BYTES or (size - ASTROBEE_HEADER_BYTES) % ASTROBEE_MARKER_BYTES:
            raise _error("wrong_size", f"malformed datagram: {size} bytes is not 8 + 40 n")
        n = (size - ASTROBEE_HEADER_BYTES) // ASTROBEE_MARKER_BYTES
        if n > self.max_markers:
            raise _error("too_many_markers", f"datagram with {n} markers (max {self.max_markers})")
        if n <= _SMALL:
            return self._parse_small(data, n)
        values = np.frombuffer(data, dtype=self._dtype)
        if not self._native:
            values = values.astype(np.float64)
        if not np.isfinite(values).all():
            raise _error("non_finite", "non-finite value in datagram")
        t = float(values[0])
        rows = values[1:].reshape(n, 5)
        ids = rows[:, :2]
        if n:
            if ids.min() < 0 or ids.max() > MAX_ID:
                raise _error("bad_id", "tcm / led ids must be integers in 0..65535")
            ids_i = ids.astype(np.int32)
            if (ids_i != ids).any():
                raise _error("bad_id", "tcm / led ids must be integers in 0..65535")
        else:
            ids_i = np.zeros((0, 2), dtype=np.int32)
        # the relay stamps its own poll time: the marker rows alone identify a tracker frame
        return _make_frame(
            t,
            ids_i[:, 0].copy(),
            ids_i[:, 1].copy(),
            rows[:, 2:5].copy(),
            self.max_abs_mm,
            signature=data[ASTROBEE_HEADER_BYTES:],
        )

    def _parse_small(self, data: bytes, n: int) -> RawFrame:
        values = struct.unpack(f"{self._struct_order}{1 + 5 * n}d", data)
        t = values[0]
        if not math.isfinite(t):
            raise _error("non_finite", "non-finite timestamp")
        keys: list[tuple[int, int]] = []
        coords: list[float] = []
        for i in range(1, 1 + 5 * n, 5):
            a, b = values[i], values[i + 1]
            if not (a.is_integer() and b.is_integer() and 0 <= a <= MAX_ID and 0 <= b <= MAX_ID):
                if not (math.isfinite(a) and math.isfinite(b)):
                    raise _error("non_finite", "non-finite id")
                raise _error("bad_id", "tcm / led ids must be integers in 0..65535")
            keys.append((int(a), int(b)))
            coords.extend(values[i + 2 : i + 5])
        return _make_frame_small(t, keys, coords, self.max_abs_mm, data[ASTROBEE_HEADER_BYTES:])

    def feed_datagram(self, data: bytes) -> list:
        """Parse one datagram, counting instead of raising; returns ``[frame]`` or ``[]``."""
        try:
            frame = self.parse(data)
        except FramingError as exc:
            self.stats.count_error(exc, len(data))
            return []
        self.stats.frames += 1
        return [frame]

    def feed(self, data: bytes) -> list:
        """Stream input is not defined for this framing (it needs datagram boundaries)."""
        raise FramingError("the astrobee framing is datagram-only; use feed_datagram")

    def reset(self) -> None:
        """Nothing to forget between datagrams (kept for the common parser interface)."""

    def resync(self) -> None:
        """Nothing to resynchronise: every datagram stands alone (kept for the common parser interface)."""

    def encode(self, device_time: float, tcm_id, led_id, xyz_mm) -> bytes:
        """One datagram: ``device_time`` (s), ids shape (N,), ``xyz_mm`` shape (N, 3) in mm."""
        tcm = np.asarray(tcm_id, dtype=np.float64).reshape(-1, 1)
        led = np.asarray(led_id, dtype=np.float64).reshape(-1, 1)
        xyz = np.asarray(xyz_mm, dtype=np.float64).reshape(-1, 3)
        rows = np.hstack([tcm, led, xyz])
        return np.concatenate([[float(device_time)], rows.ravel()]).astype(self._dtype).tobytes()


class AsciiLineFraming:
    """Parser / encoder of the KU-style ASCII line framing (TCP or serial stream, or one line per datagram).

    Parameters
    ----------
    extra_token : str, optional (default: "time_leading")
        Where the extra token is and what it means: ``"time_leading"`` / ``"time_trailing"`` (device time in
        seconds; must be a finite number) or ``"ignore_leading"`` / ``"ignore_trailing"`` (any token).
    channel_tcm : int, optional (default: 1)
        TCM id given to ``Channel<N>`` marker ids (their LED id is N).
    max_line_bytes : int, optional (default: 65536)
        Longest line kept; longer input is discarded up to the next newline.
    max_markers : int, optional (default: 512)
        Largest number of marker groups in one line.
    max_abs_mm : float, optional (default: 100000)
        Coordinates with a larger magnitude (mm) make the line invalid.
    """

    name = "ascii"
    datagram_only = False

    def __init__(
        self,
        extra_token: str = "time_leading",
        channel_tcm: int = 1,
        max_line_bytes: int = DEFAULT_MAX_LINE_BYTES,
        max_markers: int = ASTROBEE_MAX_MARKERS,
        max_abs_mm: float = DEFAULT_MAX_ABS_MM,
    ) -> None:
        if extra_token not in EXTRA_TOKEN_MODES:
            raise ValueError(f"extra_token must be one of {EXTRA_TOKEN_MODES}, got {extra_token!r}")
        if not 0 <= int(channel_tcm) <= MAX_ID:
            raise ValueError(f"channel_tcm must be in 0..{MAX_ID}, got {channel_tcm}")
        if int(max_line_bytes) < 16:
            raise ValueError(f"max_line_bytes must be at least 16, got {max_line_bytes}")
        self.extra_token = extra_token
        self.leading = extra_token.endswith("leading")
        self.time_token = extra_token.startswith("time")
        self.channel_tcm = int(channel_tcm)
        self.max_line_bytes = int(max_line_bytes)
        self.max_markers = int(max_markers)
        self.max_abs_mm = float(max_abs_mm)
        self.stats = FramingStats()
        self._buf = bytearray()
        self._discarding = False
        self._ids: dict = {}

    # -- identity -------------------------------------------------------------------------------------------
    def _marker_key(self, token: bytes) -> tuple:
        key = self._ids.get(token)
        if key is not None:
            return key
        m = _CHANNEL_RE.match(token)
        if m:
            key = (self.channel_tcm, int(m.group(1)))
        else:
            m = _PAIR_RE.match(token)
            if not m:
                raise _error("bad_id", f"bad marker id {token[:32]!r}")
            key = (int(m.group(1)), int(m.group(2)))
        if key[0] > MAX_ID or key[1] > MAX_ID:
            raise _error("bad_id", f"marker id out of range {token[:32]!r}")
        if len(self._ids) >= _ID_CACHE_LIMIT:
            self._ids.clear()
        self._ids[token] = key
        return key

    # -- parsing --------------------------------------------------------------------------------------------
    def parse_line(self, line: bytes) -> RawFrame | None:
        """Decode one line (without its newline); None for a blank line; raises :class:`FramingError`."""
        toks = line.split()
        n = len(toks)
        if n == 0:
            return None
        if n < 5 or (n - 1) % 4:
            raise _error("token_count", f"{n} tokens, expected 1 + 4 n")
        m = (n - 1) // 4
        if m > self.max_markers:
            raise _error("too_many_markers", f"line with {m} markers (max {self.max_markers})")
        if self.leading:
            extra, body = toks[0], toks[1:]
        else:
            extra, body = toks[-1], toks[:-1]
        t = math.nan
        # with a tracker time the whole line identifies a tracker frame; an ignored token may be a relay counter
        sig = line if self.time_token else b" ".join(body)
        id_tokens = body[0::4]
        del body[0::4]
        try:
            if self.time_token:
                t = float(extra)
                if not math.isfinite(t):
                    raise ValueError
            coords = list(map(float, body))
        except ValueError:
            raise _error("bad_number", "token is not a finite number") from None
        keys = [self._marker_key(tok) for tok in id_tokens]
        if m <= _SMALL:
            return _make_frame_small(t, keys, coords, self.max_abs_mm, sig)
        ids = np.array(keys, dtype=np.int32)
        return _make_frame(
            t, ids[:, 0].copy(), ids[:, 1].copy(), np.array(coords).reshape(m, 3), self.max_abs_mm, signature=sig
        )

    def _take_line(self, line: bytes, frames: list) -> None:
        if len(line) > self.max_line_bytes:
            self.stats.count_error(_error("line_too_long", f"line of {len(line)} bytes"), len(line) + 1)
            return
        try:
            frame = self.parse_line(line)
        except FramingError as exc:
            self.stats.count_error(exc, len(line) + 1)
            return
        if frame is not None:
            self.stats.frames += 1
            frames.append(frame)

    def feed(self, data: bytes) -> list:
        """Add stream bytes; returns the frames completed by them (possibly none). Never raises."""
        frames: list = []
        start = 0
        size = len(data)
        while start < size:
            nl = data.find(b"\n", start)
            if nl < 0:
                rest = size - start
                if self._discarding:
                    self.stats.bytes_discarded += rest
                elif len(self._buf) + rest > self.max_line_bytes:
                    self.stats.count_error(
                        _error("line_too_long", "no newline within max_line_bytes"), len(self._buf) + rest
                    )
                    self._buf.clear()
                    self._discarding = True
                else:
                    self._buf += data[start:]
                break
            if self._discarding:
                self.stats.bytes_discarded += nl - start + 1
                self._discarding = False
            elif self._buf:
                self._buf += data[start:nl]
                line = bytes(self._buf)
                self._buf.clear()
                self._take_line(line, frames)
            else:
                self._take_line(data[start:nl], frames)
            start = nl + 1
        return frames

    def feed_datagram(self, data: bytes) -> list:
        """Lines of one datagram (a missing final newline ends the line); independent of earlier input."""
        self.reset()
        frames = self.feed(bytes(data) if data.endswith(b"\n") else bytes(data) + b"\n")
        self.reset()
        return frames

    def reset(self) -> None:
        """Forget a partial line (call after a reconnection: the next bytes start a new stream)."""
        if self._buf:
            self.stats.bytes_discarded += len(self._buf)
        self._buf.clear()
        self._discarding = False

    def resync(self) -> None:
        """Bytes were lost before the next input: drop the partial line and the next input up to its newline
        (counted in ``bytes_discarded``), so that two line fragments never join into one wrong frame."""
        self.reset()
        self._discarding = True

    @property
    def buffered_bytes(self) -> int:
        """Bytes of the incomplete line held (never more than ``max_line_bytes``)."""
        return len(self._buf)

    # -- encoding -------------------------------------------------------------------------------------------
    def encode(self, device_time: float, tcm_id, led_id, xyz_mm, id_style: str = "channel", decimals: int = 3) -> bytes:
        """One line (with newline) for ids shape (N,) and ``xyz_mm`` shape (N, 3) in mm.

        ``id_style="channel"`` writes ``Channel<led>`` and requires every TCM id to equal ``channel_tcm``;
        ``"pair"`` writes ``<tcm>:<led>``. The device time is written with microsecond resolution, the
        coordinates with ``decimals`` decimals (an ignored extra token is written as ``0``).
        """
        if id_style not in ID_STYLES:
            raise ValueError(f"id_style must be one of {ID_STYLES}, got {id_style!r}")
        tcm = np.asarray(tcm_id, dtype=int).ravel()
        led = np.asarray(led_id, dtype=int).ravel()
        xyz = np.asarray(xyz_mm, dtype=float).reshape(-1, 3)
        if id_style == "channel":
            if (tcm != self.channel_tcm).any():
                raise ValueError(f"id_style 'channel' needs every tcm id equal to channel_tcm={self.channel_tcm}")
            ids = [f"Channel{v}" for v in led.tolist()]
        else:
            ids = [f"{a}:{b}" for a, b in zip(tcm.tolist(), led.tolist())]
        fmt = f"{{}} {{:.{decimals}f}} {{:.{decimals}f}} {{:.{decimals}f}}"
        groups = " ".join(fmt.format(i, *p) for i, p in zip(ids, xyz.tolist()))
        extra = f"{float(device_time):.6f}" if self.time_token else "0"
        return (f"{extra} {groups}\n" if self.leading else f"{groups} {extra}\n").encode("ascii")


def make_framing(name: str, **options):
    """Framing object by name (``"astrobee"`` or ``"ascii"``) with its keyword options."""
    if name == "astrobee":
        return AstrobeeFraming(**options)
    if name == "ascii":
        return AsciiLineFraming(**options)
    raise ValueError(f"unknown framing {name!r} (expected 'astrobee' or 'ascii')")
