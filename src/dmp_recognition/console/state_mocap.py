"""Console state of the mocap input panel: marker frames, rates, drops (a part of
:class:`~dmp_recognition.console.state.ConsoleState`)."""

from __future__ import annotations

from dmp_recognition.console.views import (
    MOCAP_REDRAW_M,
    MarkerView,
    PanelState,
    _count,
    _moved,
)


class MocapPanel(PanelState):
    """Mocap input panel: marker frames (part of :class:`ConsoleState`: its lock, clocks,
    counters and views are set up there)."""

    # ------------------------------------------------------------------ mocap
    def on_marker_frame(self, msg) -> None:
        """A ``dmp_recognition/MarkerFrame`` (``~marker_frames``)."""
        now = self.clock()
        with self._lock:
            m = self.mocap
            m.frames += 1
            _count(self._frame_rate, now, self._last_frame_mono, self.stale_after)
            self._last_frame_mono = now
            m.frame_id = msg.header.frame_id
            seq = int(msg.sequence)
            if self._last_seq is not None:
                if seq > self._last_seq + 1:
                    gap = seq - self._last_seq - 1
                    m.drops += gap
                    self._drop_times.extend([now] * min(gap, 10_000))
                elif seq <= self._last_seq:
                    m.restarts += 1
                    self.log(
                        "warn", "mocap", f"driver sequence jumped back ({self._last_seq} -> {seq}): driver restarted?"
                    )
            self._last_seq = seq
            markers = []
            tcm, led = list(msg.tcm_ids), list(msg.led_ids)
            for k, pos in enumerate(msg.positions):
                if k < len(msg.names) and msg.names[k]:
                    name = msg.names[k]
                else:
                    name = f"{tcm[k] if k < len(tcm) else '?'}:{led[k] if k < len(led) else '?'}"
                vis = bool(msg.visible[k]) if k < len(msg.visible) else False
                markers.append(MarkerView(name, vis, (float(pos.x), float(pos.y), float(pos.z))))
            m.markers = markers
            m.total = len(markers)
            m.visible = sum(mk.visible for mk in markers)
            key = [hash((mk.name, mk.visible)) for mk in markers] + [
                c for mk in markers if mk.visible for c in mk.position
            ]
            if _moved(key, self._drawn_markers, MOCAP_REDRAW_M):
                self._drawn_markers = key
                self._touch("mocap")
