"""Liveness of the ROS master and of the stack's nodes, by XML-RPC pings with timeouts (no rospy).

rospy itself never says that the master or a publisher went away (topics keep flowing peer to peer, and a
killed node stays registered with the master). :class:`GraphProbe` asks the master directly
(``getPid``, ``lookupNode``, ``getParam``) and pings each node's own XML-RPC server (``getPid``, as
``rosnode ping`` does), every call bounded by a socket timeout. :class:`HealthMonitor` runs the probe
periodically in a daemon thread and reports into a :class:`~dmp_recognition.console.state.ConsoleState`.
"""

from __future__ import annotations

import http.client
import socket
import threading
import xmlrpc.client
from collections.abc import Callable
from typing import Any


class ProbeError(RuntimeError):
    """The master or a node did not answer (refused, timed out, bad reply); the message says which."""


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float) -> None:
        super().__init__()
        self.timeout_s = timeout_s

    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = self.timeout_s
        return conn


def _proxy(uri: str, timeout_s: float) -> xmlrpc.client.ServerProxy:
    return xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(timeout_s), allow_none=True)


def _call(uri: str, timeout_s: float, method: str, *args) -> tuple[Any, Any, Any]:
    """One call of the ROS master/slave XML-RPC API (timeout in seconds): ``(code, status message, value)``."""
    code, msg, value = getattr(_proxy(uri, timeout_s), method)(*args)
    return code, msg, value


def _describe(exc: Exception) -> str:
    if isinstance(exc, ConnectionRefusedError):
        return "connection refused"
    if isinstance(exc, (socket.timeout, TimeoutError)):
        return "timed out"
    return f"{type(exc).__name__}: {exc}"


_ERRORS = (OSError, http.client.HTTPException, xmlrpc.client.Error, ValueError)


class GraphProbe:
    """XML-RPC questions to the master and the nodes, each bounded by ``timeout_s``.

    Parameters
    ----------
    master_uri : str
        E.g. ``http://127.0.0.1:11311/``.
    caller_id : str, optional (default: "/operator_console_probe")
        Caller id sent with each request.
    timeout_s : float, optional (default: 0.5)
        Socket timeout of every request, s.
    """

    def __init__(self, master_uri: str, caller_id: str = "/operator_console_probe", timeout_s: float = 0.5) -> None:
        self.master_uri = master_uri
        self.caller_id = caller_id
        self.timeout_s = float(timeout_s)

    def _master(self, method: str, *args) -> tuple[Any, Any, Any]:
        try:
            code, msg, value = _call(self.master_uri, self.timeout_s, method, self.caller_id, *args)
        except _ERRORS as exc:
            raise ProbeError(f"master {self.master_uri}: {_describe(exc)}") from exc
        return code, msg, value

    def master_pid(self) -> int:
        """Process id of the master (changes when the master is restarted); raises :class:`ProbeError`."""
        code, msg, pid = self._master("getPid")
        if code != 1:
            raise ProbeError(f"master {self.master_uri}: getPid failed: {msg}")
        return int(pid)

    def node_state(self, name: str) -> tuple:
        """``(state, detail)`` of node ``name``: ``up`` (answers), ``missing`` (not registered with the
        master) or ``dead`` (registered, but its XML-RPC server does not answer).

        Raises :class:`ProbeError` when the master itself does not answer.
        """
        code, msg, uri = self._master("lookupNode", name)
        if code != 1:
            return "missing", "not registered with the master"
        try:
            ncode, nmsg, pid = _call(uri, self.timeout_s, "getPid", self.caller_id)
        except _ERRORS as exc:
            return "dead", f"registered at {uri} but {_describe(exc)}"
        if ncode != 1:
            return "dead", f"{uri} answered getPid with an error: {nmsg}"
        return "up", f"pid {pid} at {uri}"

    def get_param(self, key: str):
        """Value of parameter ``key`` (None when unset); raises :class:`ProbeError` when the master is down."""
        code, _msg, value = self._master("getParam", key)
        return value if code == 1 else None


class HealthMonitor:
    """Periodic master / node checks in a daemon thread, reported into a ``ConsoleState``.

    Parameters
    ----------
    probe : GraphProbe
    state : ConsoleState
    nodes : dict of str to str
        Role (``recognizer``, ``controller``) -> node name.
    period_s : float, optional (default: 1.0)
        Seconds between checks.
    on_master_restart : callable, optional
        Called (in the monitor thread) when the master's pid changes or the master comes back after being down:
        a new master knows none of the console's subscriptions, which must be made again.
    on_node_up : callable, optional
        ``on_node_up(role, name)`` when a node becomes reachable (e.g. to read its parameters).
    """

    def __init__(
        self,
        probe: GraphProbe,
        state,
        nodes: dict,
        period_s: float = 1.0,
        on_master_restart: Callable | None = None,
        on_node_up: Callable | None = None,
    ) -> None:
        self.probe, self.state, self.nodes = probe, state, dict(nodes)
        self.period_s = float(period_s)
        self.on_master_restart, self.on_node_up = on_master_restart, on_node_up
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="console health", daemon=True)
        self._pid: int | None = None
        self._was_down = False
        self._node_states: dict = {}
        self.checks = 0

    def start(self) -> HealthMonitor:
        """Start the thread; returns self."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (returns within one probe timeout)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2 * self.probe.timeout_s + self.period_s)

    def check_once(self) -> None:
        """One round of checks (master, then every node)."""
        try:
            pid = self.probe.master_pid()
        except ProbeError as exc:
            self._was_down = True
            self.state.set_master(self.probe.master_uri, False, str(exc))
            self._node_states.clear()
            self.checks += 1
            return
        restarted = self._pid is not None and (pid != self._pid or self._was_down)
        self._pid, self._was_down = pid, False
        self.state.set_master(self.probe.master_uri, True, f"pid {pid}")
        if restarted:
            self.state.log("warn", "ros", "ROS master restarted: subscribing again")
            self._node_states.clear()
            if self.on_master_restart is not None:
                self.on_master_restart()
        for role, name in self.nodes.items():
            try:
                st, detail = self.probe.node_state(name)
            except ProbeError as exc:
                st, detail = "unknown", str(exc)
            self.state.set_node(role, st, detail)
            if st == "up" and self._node_states.get(role) != "up" and self.on_node_up is not None:
                self.on_node_up(role, name)
            self._node_states[role] = st
        self.checks += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.check_once()
            except Exception as exc:  # noqa: BLE001 - the monitor must keep running; the failure is shown
                self.state.log("error", "console", f"health check failed: {type(exc).__name__}: {exc}")
            self._stop.wait(self.period_s)
