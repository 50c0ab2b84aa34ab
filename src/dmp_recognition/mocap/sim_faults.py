"""Fault injector of the VZ4000 device simulator: marker noise, drops, relay re-polls, half-updated frames,
detectably corrupted bytes and periodic outages, all drawn from one seeded generator (reproducible runs)."""

from __future__ import annotations

import numpy as np

GARBAGE = bytes(range(0x80, 0x100)) + b"#$%&*?@[]^{|}~QXZ"  # never valid inside a number or an id


class Outages:
    """Periodic outages: up ``every_s`` seconds, then down ``for_s`` seconds, and so on (times in seconds on the
    caller's clock); ``every_s`` None: never down."""

    def __init__(self, every_s: float | None, for_s: float, start_s: float) -> None:
        self.every_s, self.for_s = every_s, float(for_s)
        self.down = False
        self._next_down = start_s + (every_s or 0.0)
        self._up_at = 0.0

    def update(self, now_s: float) -> str | None:
        """``"down"`` or ``"up"`` when the state changes at ``now_s``, else None."""
        if self.every_s is None:
            return None
        if not self.down and now_s >= self._next_down:
            self.down = True
            self._up_at = now_s + self.for_s
            return "down"
        if self.down and now_s >= self._up_at:
            self.down = False
            self._next_down = now_s + self.every_s
            return "up"
        return None


class FaultInjector:
    """The simulator's random faults (probabilities per frame, noise in mm; see ``SimOptions``)."""

    def __init__(self, options) -> None:
        self.options = options
        self.rng = np.random.default_rng(options.seed)

    def happens(self, prob: float) -> bool:
        """True with probability ``prob`` (no draw when ``prob`` is 0, so a fault-free run stays unperturbed)."""
        return bool(prob) and self.rng.random() < prob

    def noisy(self, mm: np.ndarray, in_trial: bool) -> np.ndarray:
        """Device coordinates (mm) with white noise added: ``noise_mm`` everywhere, ``rest_noise_mm`` on the
        wrist in the simulator's own rest frames; rows with a non-finite coordinate become zeros (not visible)."""
        o = self.options
        if o.noise_mm > 0:
            mm = mm + self.rng.normal(0.0, o.noise_mm, mm.shape)
        if not in_trial and o.rest_noise_mm > 0:
            mm[0] += self.rng.normal(0.0, o.rest_noise_mm, 3)
        mm[~np.isfinite(mm).all(axis=1)] = 0.0
        return mm

    def corrupt(self, data: bytes, framing: str) -> bytes:
        """``data`` damaged so that the framing rejects it: a datagram truncated or a value set to NaN
        (astrobee), garbage bytes inserted in a line (ascii)."""
        rng = self.rng
        if framing == "astrobee":
            if rng.random() < 0.5 or len(data) < 16:
                return data[: max(1, len(data) - int(rng.integers(1, 8)))]  # truncated: wrong size
            b = bytearray(data)
            slot = 8 * int(rng.integers(1, len(data) // 8))
            b[slot : slot + 8] = b"\xff" * 8  # NaN
            return bytes(b)
        n = int(rng.integers(3, 12))
        garbage = bytes(rng.choice(np.frombuffer(GARBAGE, dtype=np.uint8), n).tolist())
        pos = int(rng.integers(0, max(1, len(data) - 1)))
        return data[:pos] + garbage + data[pos:]

    def half(self, mm: np.ndarray, prev_mm: np.ndarray | None) -> np.ndarray | None:
        """A half-updated copy of ``mm`` (1 to M-1 markers still at ``prev_mm``), or None when not possible."""
        if prev_mm is None or mm.shape[0] < 2 or prev_mm.shape != mm.shape:
            return None
        m = mm.shape[0]
        old = self.rng.choice(m, size=int(self.rng.integers(1, m)), replace=False)
        out = mm.copy()
        out[old] = prev_mm[old]
        return out
