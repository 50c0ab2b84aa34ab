"""What is wrong with the driver's input, and what to do: ``(level, text)`` from a snapshot of its counters.

The driver publishes the result in ``driver_status_t.level`` / ``diagnosis`` and on its stdout status line.
The driver is OK only while frames are published; otherwise the text names the likely cause:

- not connected: the transport's error and the usual fix (relay not running, device path, permissions, port in
  use);
- connected but nothing received: is the relay sending to this host and port;
- input but no valid frame: the framing does not match (the bytes look like the other framing: ``astrobee``
  float64 datagrams or ``ascii`` lines), or ASCII lines whose extra token is elsewhere
  (``framing.ascii.extra_token``);
- frames parsed but none published: which stage dropped them (time gate, repeats);
- frames published, but configured markers never seen: their names and (TCM, LED) ids, and the ids the device
  does send; markers present but never visible;
- degraded (WARN): malformed input, implausible device times, the driver falling behind, an input rate far from
  ``expected_rate_hz`` (the drop count assumes that rate), processing failures.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
LEVEL_NAMES = {LEVEL_OK: "OK", LEVEL_WARN: "WARN", LEVEL_ERROR: "ERROR"}
STALE_PERIODS = 10  # no frame for this many device periods (and at least STALE_MIN_S) is an outage
STALE_MIN_S = 2.0
MARKER_CHECK_FRAMES = 30  # published frames before configured markers that never appeared are reported
MALFORMED_WARN_FRACTION = 0.05
RATE_WARN_FACTOR = 1.5  # input rate above factor x expected, or below expected / factor, is reported
RATE_CHECK_S = 3.0  # only once the driver has been receiving this long
MAX_IDS_SHOWN = 8


@dataclass
class Snapshot:
    """The driver's state at one moment (counters are totals; times in seconds)."""

    time_s: float
    connected: bool
    source: str
    transport_kind: str
    framing: str
    counters: dict
    last_error: str = ""
    seconds_since_last_frame: float = -1.0
    expected_rate_hz: float = 30.0
    device_rate_hz: float = math.nan  # from the device-time steps of published frames
    markers: list = field(default_factory=list)  # (name, tcm, led, times present, times visible)
    unconfigured_ids: list = field(default_factory=list)  # (tcm, led) seen in device frames, not configured
    rejected_sample: bytes = b""  # the start of the last input the framing rejected
    error_kinds: dict = field(default_factory=dict)


def guess_framing(sample: bytes) -> str | None:
    """``"ascii"``, ``"astrobee"`` or None: which relay framing the bytes ``sample`` look like."""
    if not sample:
        return None
    text = sum(1 for b in sample if 32 <= b < 127 or b in (9, 10, 13))
    if text >= 0.95 * len(sample):
        toks = sample.split()
        if toks and (
            any(t.startswith(b"Channel") or b":" in t for t in toks)
            or sum(1 for t in toks if _is_number(t)) >= 0.5 * len(toks)
        ):
            return "ascii"
        return None
    n = len(sample)
    if n >= 48 and (n - 8) % 40 == 0:
        values = struct.unpack(f"<{n // 8}d", sample)
        ids = [v for i, v in enumerate(values[1:]) if i % 5 < 2]
        if all(math.isfinite(v) for v in values) and all(v.is_integer() and 0 <= v <= 65535 for v in ids):
            return "astrobee"
    return None


def _is_number(tok: bytes) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _not_connected(s: Snapshot) -> str:
    err = s.last_error or "no connection yet"
    low = err.lower()
    if "refused" in low:
        hint = "is the relay running and listening on that host and port?"
    elif "no such file" in low or "could not open port" in low:
        hint = "check transport.serial.port / --source (the device path; ls /dev/ttyUSB* /dev/ttyACM*)"
    elif "permission" in low:
        hint = "no permission on the device: add the user to the 'dialout' group (then log in again)"
    elif "address already in use" in low:
        hint = "another program (another driver?) already listens on that port"
    elif "assign requested address" in low or "name or service" in low:
        hint = "that host is not an address of this machine (udp.host: 0.0.0.0 listens on all)"
    elif "timed out" in low or "unreachable" in low:
        hint = "the relay host does not answer: check its address and the network"
    else:
        hint = "the driver keeps retrying"
    return f"not connected to {s.source}: {err}; {hint}"


def _framing_advice(s: Snapshot) -> str:
    guess = guess_framing(s.rejected_sample)
    other = {"astrobee": "ascii", "ascii": "astrobee"}[s.framing]
    if guess == other:
        how = f"framing.kind: {other} (--framing {other})"
        if other == "astrobee" and s.transport_kind != "udp":
            how += " over the udp transport"
        return f"check framing (astrobee/ascii): the input looks like {other} data, not {s.framing}; set {how}"
    if s.framing == "ascii" and set(s.error_kinds) <= {"bad_number", "bad_id"} and guess == "ascii":
        return (
            "check framing.ascii.extra_token (time_leading / time_trailing / ignore_leading / "
            "ignore_trailing): the lines have the right token count but not where the driver expects them"
        )
    return f"check framing (astrobee/ascii): the driver expects {s.framing}"


def _markers(s: Snapshot) -> list:
    out = []
    never = [f"{name} ({tcm}:{led})" for name, tcm, led, present, _ in s.markers if present == 0]
    if never:
        ids = s.unconfigured_ids
        sent = ", ".join(f"{tcm}:{led}" for tcm, led in ids[:MAX_IDS_SHOWN])
        more = "" if len(ids) <= MAX_IDS_SHOWN else f" and {len(ids) - MAX_IDS_SHOWN} more"
        tail = f"; the device sends unconfigured ids {sent}{more}" if sent else ""
        out.append(
            f"configured markers never seen: {', '.join(never)} (tcm:led){tail}; check markers in the configuration"
        )
    dark = [n for n, _, _, present, visible in s.markers if present > 0 and visible == 0]
    if dark:
        out.append(f"markers never visible (zero coordinates: occluded or a flat battery): {', '.join(dark)}")
    return out


def diagnose(now: Snapshot, before: Snapshot | None, started_s: float) -> tuple[int, str]:
    """``(LEVEL_*, text)`` for the driver at ``now``; ``before`` is the previous snapshot (rates over that
    window), ``started_s`` the time the driver started (same clock as ``Snapshot.time_s``)."""
    c = now.counters
    if not now.connected:
        return LEVEL_ERROR, _not_connected(now)
    stale_s = max(STALE_MIN_S, STALE_PERIODS / max(now.expected_rate_hz, 1e-9))
    if c["frames_published"] == 0:
        if c["frames_parsed"] == 0 and c["parse_errors"] > 0:
            return LEVEL_ERROR, (
                f"no valid frame in {c['parse_errors']} inputs ({now.last_error}); {_framing_advice(now)}"
            )
        if c["frames_parsed"] > 0:
            why = [
                f"{c[k]} {k.replace('_', ' ')}"
                for k in ("time_rejections", "frames_repeated", "frames_half_updated", "internal_errors")
                if c[k]
            ]
            return LEVEL_ERROR, f"{c['frames_parsed']} frames parsed but none published ({', '.join(why) or '?'})"
        if now.time_s - started_s >= stale_s:
            where = "datagram on" if now.transport_kind == "udp" else "data from"
            return LEVEL_ERROR, (
                f"connected, but no {where} {now.source} yet: is the relay running and sending to this host and port?"
            )
        return LEVEL_WARN, "waiting for the first frame"
    if now.seconds_since_last_frame > stale_s:
        return LEVEL_ERROR, (
            f"no frame for {now.seconds_since_last_frame:.1f} s from {now.source} (relay stopped, "
            f"tracker idle, or input rejected: {now.last_error or 'no error'})"
        )
    issues = _markers(now) if c["frames_published"] >= MARKER_CHECK_FRAMES else []
    if before is not None:
        d = {k: c[k] - before.counters.get(k, 0) for k in c}
        inputs = d["frames_parsed"] + d["parse_errors"]
        if d["parse_errors"] and d["parse_errors"] >= MALFORMED_WARN_FRACTION * inputs:
            issues.append(f"{100.0 * d['parse_errors'] / inputs:.0f} % of the input malformed ({now.last_error})")
        if d["time_rejections"]:
            issues.append(
                f"{d['time_rejections']} frames with an implausible device time dropped (clock jump or corrupt data)"
            )
        if d["bytes_overflowed"]:
            issues.append(f"the driver fell behind: {d['bytes_overflowed']} received bytes dropped")
        if d["internal_errors"]:
            issues.append(f"{d['internal_errors']} frames failed processing ({now.last_error})")
        r, e = now.device_rate_hz, now.expected_rate_hz
        if (
            math.isfinite(r)
            and now.time_s - started_s >= RATE_CHECK_S
            and (r > RATE_WARN_FACTOR * e or r < e / RATE_WARN_FACTOR)
        ):
            issues.append(
                f"the device sends {r:.3g} Hz but expected_rate_hz is {e:g}: the dropped-frame count "
                f"assumes the expected rate (set it, or --rate)"
            )
    if issues:
        return LEVEL_WARN, "; ".join(issues)
    return LEVEL_OK, ""
