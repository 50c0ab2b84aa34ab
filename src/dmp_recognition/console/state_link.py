"""Console state of the status line: the ROS master and the nodes (a part of
:class:`~dmp_recognition.console.state.ConsoleState`)."""

from __future__ import annotations

from dmp_recognition.console.views import (
    ROLES,
    PanelState,
    _float,
)


class LinkPanel(PanelState):
    """Status line: ROS master, nodes, recognizer parameters (part of :class:`ConsoleState`: its lock, clocks,
    counters and views are set up there)."""

    # ------------------------------------------------------------------ links
    def set_master(self, uri: str, up: bool, detail: str = "") -> None:
        """Result of a master ping; logs transitions."""
        with self._lock:
            state = "up" if up else "down"
            old = self.link.master
            self.link.master_uri, self.link.master, self.link.master_detail = uri, state, detail
            if old != state:
                if up:
                    self.log("ok", "ros", f"ROS master at {uri} is reachable")
                else:
                    what = "lost" if old == "up" else "not reachable"
                    self.log(
                        "error",
                        "ros",
                        f"ROS master at {uri} {what}: {detail or 'no answer'} -- is the stack "
                        f"running (roscore / make demo)?",
                    )
                    for node in self.link.nodes.values():
                        node.state, node.detail = "unknown", "master down"
                    self._diag_time.clear()  # diagnostics lines are STALE until fresh statuses arrive
            self._touch("link")

    def set_ros_ready(self, ready: bool, detail: str = "") -> None:
        """rospy initialised and subscribed (or not, with the reason)."""
        with self._lock:
            if ready and not self.link.ros_ready:
                self.log("ok", "ros", f"connected to ROS ({detail})" if detail else "connected to ROS")
            self.link.ros_ready, self.link.ros_detail = ready, detail
            self._touch("link")

    def set_node(self, role: str, state: str, detail: str = "") -> None:
        """Liveness of the recognizer or controller node (``up``, ``missing``, ``dead``, ``unknown``)."""
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        with self._lock:
            node = self.link.nodes[role]
            old = node.state
            node.state, node.detail = state, detail
            if old != state and state != "unknown":
                if state == "up":
                    self.log("ok", role, f"{role} node {node.name} is running")
                elif state == "dead" or old == "up":
                    self.log(
                        "error",
                        role,
                        f"{role} node {node.name} died ({detail})"
                        if old == "up"
                        else f"{role} node {node.name} is not answering ({detail})",
                    )
                else:
                    self.log("warn", role, f"{role} node {node.name} is not running ({detail})")
            self._touch("link")

    def set_recognizer_params(self, params: dict) -> None:
        """Parameters read from the recognizer's private namespace (segmentation, upsilon, model_path, input,
        markers); its LCM input (URL, channel, marker names) becomes :attr:`recognizer_source`."""
        with self._lock:
            inp = params.get("input") or {}
            markers = params.get("markers") or {}
            objs = markers.get("objects")
            objs = list(objs.values()) if isinstance(objs, dict) else (list(objs) if objs else None)
            source = {
                "lcm_url": inp.get("lcm_url") or None,
                "channel": inp.get("channel") or None,
                "wrist": markers.get("wrist") or None,
                "objects": objs,
            }
            if any(source.values()) and source != self.recognizer_source:
                self.recognizer_source = source
                self.log(
                    "info",
                    "recognizer",
                    f"recognizer input: LCM {source['lcm_url'] or '(LCM default URL)'} "
                    f"channel {source['channel'] or '?'}",
                )
            seg = params.get("segmentation") or {}
            rd = _float(seg.get("rest_duration"))
            md = _float(seg.get("max_episode_duration"))
            if rd is not None and rd >= 0:
                self.rest_duration = rd
            if md is not None and md > 0:
                self.max_episode_duration = md
            r = self.recognition
            if r.threshold is None and _float(params.get("upsilon")) is not None:
                r.threshold = float(params["upsilon"])
            if not r.model and params.get("model_path"):
                r.model = str(params["model_path"])
            self._touch("recognition")
