"""rospy client layer of the console (thin): subscribers into the state model, service proxies with timeouts.

Nothing here blocks the UI thread:

- ``rospy.init_node`` (which waits for the master) runs in a background thread with ``disable_signals=True``
  (the app owns the terminal and Ctrl-C), and only once the master answers a ping (rospy cannot be shut down
  cleanly while ``init_node`` waits); until then every command fails at once with "not connected";
- every service call runs in its own thread (:func:`~dmp_recognition.console.client.call_in_thread`) and first
  waits at most the timeout for the service to exist;
- a :class:`~dmp_recognition.console.health.HealthMonitor` pings the master and the two nodes every
  ``ros.health_period`` seconds and re-creates the subscriptions when the master was restarted.

rospy's console logging is sent to a file (``$ROS_HOME/log/<node>-<pid>.log`` via a logging configuration
written at start-up) so that it never writes over the terminal UI.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from concurrent.futures import Future
from typing import TYPE_CHECKING

from dmp_recognition.console.client import CallFailed, StackClient, call_in_thread
from dmp_recognition.console.config import RosSection
from dmp_recognition.console.health import GraphProbe, HealthMonitor, ProbeError

if TYPE_CHECKING:
    from dmp_recognition.console.state import ConsoleState

DEFAULT_MASTER_URI = "http://localhost:11311/"
SUBSCRIBER_QUEUE = 100
RECOGNIZER_PARAMS = ("segmentation", "upsilon", "model_path", "mode", "input", "markers")
WAIT_FRACTION = 0.8  # share of a call's timeout spent waiting for the service to exist (the rest: the call)

_LOGGING_YAML = """\
version: 1
disable_existing_loggers: false
formatters:
  plain: {{format: "[%(name)s][%(levelname)s] %(asctime)s: %(message)s"}}
handlers:
  file: {{class: logging.FileHandler, filename: "{path}", formatter: plain, level: DEBUG}}
loggers:
  rosout: {{level: INFO, handlers: [file], propagate: false}}
root: {{level: INFO, handlers: [file]}}
"""


def master_uri() -> str:
    """``$ROS_MASTER_URI`` or ROS's default."""
    return os.environ.get("ROS_MASTER_URI") or DEFAULT_MASTER_URI


def quiet_ros_logging(node_name: str) -> tuple:
    """Point rospy's logging at a file (no terminal output); returns ``(log file, logging configuration file)``.

    Sets ``ROS_PYTHON_LOG_CONFIG_FILE`` to a logging configuration written to a temporary file, which rospy
    reads in ``init_node`` (the caller removes it afterwards).
    """
    import rospkg

    log_dir = rospkg.get_log_dir()
    try:
        os.makedirs(log_dir, exist_ok=True)
    except OSError:
        log_dir = tempfile.gettempdir()
    path = os.path.join(log_dir, f"{node_name.strip('/').replace('/', '_')}-{os.getpid()}.log")
    fd, conf = tempfile.mkstemp(prefix="operator_console_logging_", suffix=".yaml")
    with os.fdopen(fd, "w") as fh:
        fh.write(_LOGGING_YAML.format(path=path.replace("\\", "/").replace('"', '\\"')))
    os.environ["ROS_PYTHON_LOG_CONFIG_FILE"] = conf
    return path, conf


class RosClient(StackClient):
    """The stack over rospy (see the module docstring).

    Parameters
    ----------
    ros : RosSection
        Node names, topic names, timeouts (``config/console.yaml`` section ``ros``).
    init_node : bool, optional (default: True)
        False when the process has already called ``rospy.init_node`` (tests, embedding).
    """

    def __init__(self, ros: RosSection, init_node: bool = True) -> None:
        self.ros = ros
        self.init_node = init_node
        self.master_uri = master_uri()
        self.state: ConsoleState | None = None
        self.ready = threading.Event()
        self.log_path = ""
        self._subs: list = []
        self._sub_lock = threading.Lock()
        self._stopped = False
        self._stop_event = threading.Event()
        self._init_started = False
        self.services = {
            "arm": ros.controller("arm"),
            "estop": ros.controller("estop"),
            "reset_estop": ros.controller("reset"),
            "reset_episode": ros.recognizer("reset"),
            "set_threshold": ros.recognizer("set_threshold"),
            "load_model": ros.recognizer("load_model"),
        }
        self.topics = {
            "signals": ros.recognizer("signals"),
            "decision": ros.recognizer("decision"),
            "marker_frames": ros.recognizer("marker_frames"),
            "diagnostics": ros.diagnostics_topic,
            "joint_states": ros.joint_states_topic,
            "face_state": ros.controller("face_state"),
            "events": ros.controller("events"),
            "armed": ros.controller("armed"),
            "estopped": ros.controller("estopped"),
        }
        self.health: HealthMonitor | None = None

    def describe(self) -> str:
        """The master URI."""
        return self.master_uri

    @property
    def _state(self) -> ConsoleState:
        if self.state is None:
            raise RuntimeError("RosClient.start(state) has not been called")
        return self.state

    # ------------------------------------------------------------------ life cycle
    def start(self, state: ConsoleState) -> None:
        """Start rospy (background thread) and the health checks; returns at once."""
        self.state = state
        state.link.master_uri = self.master_uri
        probe = GraphProbe(self.master_uri, f"/{self.ros.node_name}_probe_{os.getpid()}", self.ros.health_timeout)
        self.health = HealthMonitor(
            probe,
            state,
            {"recognizer": self.ros.recognizer_node, "controller": self.ros.controller_node},
            period_s=self.ros.health_period,
            on_master_restart=self._resubscribe,
            on_node_up=self._on_node_up,
        )
        self.health.start()
        threading.Thread(target=self._init_ros, name="console rospy init", daemon=True).start()

    def _init_ros(self) -> None:
        import rospy

        try:
            if self.init_node:
                self.log_path, conf = quiet_ros_logging(self.ros.node_name)
                self._state.set_ros_ready(False, f"waiting for the ROS master at {self.master_uri}")
                # init_node blocks until the master answers, and rospy deadlocks when shut down meanwhile: start it
                # only once the master answers a ping (the console can then always exit)
                while not self._stopped and not self._master_answers():
                    self._stop_event.wait(self.ros.health_period)
                if self._stopped:
                    return
                self._init_started = True
                try:
                    rospy.init_node(self.ros.node_name, anonymous=True, disable_signals=True)
                finally:
                    with contextlib.suppress(OSError):
                        os.remove(conf)
            if self._stopped or rospy.is_shutdown():
                return
            self._subscribe()
        except Exception as exc:  # noqa: BLE001 - shown in the UI instead of a traceback in a thread
            self._state.set_ros_ready(False, f"rospy start-up failed: {type(exc).__name__}: {exc}")
            self._state.log("error", "ros", f"rospy start-up failed: {type(exc).__name__}: {exc}")
            return
        self.ready.set()
        detail = rospy.get_name() + (f", rospy log {self.log_path}" if self.log_path else "")
        self._state.set_ros_ready(True, detail)
        if self.health is not None and self.health._node_states.get("recognizer") == "up":
            self._on_node_up("recognizer", self.ros.recognizer_node)

    def _master_answers(self) -> bool:
        try:
            GraphProbe(
                self.master_uri, f"/{self.ros.node_name}_init_{os.getpid()}", self.ros.health_timeout
            ).master_pid()
            return True
        except ProbeError:
            return False

    def _subscribe(self) -> None:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        from dmp_recognition.msg import Decision, FaceState, MarkerFrame, ReactionEvent, RecognitionSignals

        st, t = self._state, self.topics
        spec = [
            (t["signals"], RecognitionSignals, st.on_signals),
            (t["decision"], Decision, st.on_decision),
            (t["marker_frames"], MarkerFrame, st.on_marker_frame),
            (t["diagnostics"], DiagnosticArray, st.on_diagnostics),
            (t["joint_states"], JointState, st.on_joint_states),
            (t["face_state"], FaceState, st.on_face_state),
            (t["events"], ReactionEvent, st.on_reaction_event),
            (t["armed"], Bool, st.on_armed),
            (t["estopped"], Bool, st.on_estopped),
        ]
        with self._sub_lock:
            for sub in self._subs:
                sub.unregister()
            self._subs = [
                rospy.Subscriber(name, cls, self._guard(cb, name), queue_size=SUBSCRIBER_QUEUE)
                for name, cls, cb in spec
            ]

    def _guard(self, callback, topic: str):
        def run(msg) -> None:
            try:
                callback(msg)
            except Exception as exc:  # noqa: BLE001 - a malformed message must not kill the subscriber thread
                self._state.log("error", "console", f"cannot show a message of {topic}: {type(exc).__name__}: {exc}")

        return run

    def _resubscribe(self) -> None:
        if self.ready.is_set() and not self._stopped:
            self._subscribe()

    def _on_node_up(self, role: str, name: str) -> None:
        if role != "recognizer" or self.health is None:
            return
        try:
            params = {k: self.health.probe.get_param(f"{name.rstrip('/')}/{k}") for k in RECOGNIZER_PARAMS}
        except Exception as exc:  # noqa: BLE001 - parameters are optional (fallbacks from config/console.yaml)
            self._state.log("warn", "recognizer", f"cannot read the recognizer's parameters: {exc}")
            return
        self._state.set_recognizer_params({k: v for k, v in params.items() if v is not None})

    def stop(self) -> None:
        """Stop the health checks and rospy (when this client initialised it; also ends an ``init_node`` still
        waiting for the master, so that the process can exit)."""
        self._stopped = True
        self._stop_event.set()
        if self.health is not None:
            self.health.stop()
        if self.ready.is_set():
            with self._sub_lock:
                for sub in self._subs:
                    sub.unregister()
                self._subs = []
        if self.init_node and self._init_started:
            import rospy

            rospy.signal_shutdown("operator console closed")

    # ------------------------------------------------------------------ services
    def _call(self, key: str, srv_type, request: tuple, timeout_s: float, answer) -> Future:
        name = self.services[key]

        def fn():
            import rospy

            if not self.ready.is_set():
                raise CallFailed(
                    f"not connected to ROS (master {self.master_uri} not reachable yet); {name} not called"
                )
            try:
                rospy.wait_for_service(name, timeout=WAIT_FRACTION * timeout_s)
            except rospy.ROSException as exc:
                raise CallFailed(f"service {name} is not available ({exc}): is the node running?") from exc
            try:
                resp = rospy.ServiceProxy(name, srv_type)(*request)
            except rospy.ServiceException as exc:
                raise CallFailed(f"{name} failed: {exc}") from exc
            return answer(resp)

        return call_in_thread(fn, name, timeout_s)

    @staticmethod
    def _plain(resp) -> tuple:
        return resp.success, resp.message, {}

    def arm(self, on: bool) -> Future:
        """Controller ``~arm`` (std_srvs/SetBool)."""
        from std_srvs.srv import SetBool

        return self._call("arm", SetBool, (bool(on),), self.ros.service_timeout, self._plain)

    def estop(self) -> Future:
        """Controller ``~estop`` (std_srvs/Trigger)."""
        from std_srvs.srv import Trigger

        return self._call("estop", Trigger, (), self.ros.service_timeout, self._plain)

    def reset_estop(self) -> Future:
        """Controller ``~reset`` (std_srvs/Trigger)."""
        from std_srvs.srv import Trigger

        return self._call("reset_estop", Trigger, (), self.ros.service_timeout, self._plain)

    def reset_episode(self) -> Future:
        """Recognizer ``~reset`` (std_srvs/Trigger)."""
        from std_srvs.srv import Trigger

        return self._call("reset_episode", Trigger, (), self.ros.service_timeout, self._plain)

    def set_threshold(self, value: float) -> Future:
        """Recognizer ``~set_threshold`` (dmp_recognition/SetThreshold)."""
        from dmp_recognition.srv import SetThreshold

        return self._call(
            "set_threshold",
            SetThreshold,
            (float(value),),
            self.ros.service_timeout,
            lambda r: (r.success, r.message, {"applied": bool(r.applied)}),
        )

    def load_model(self, path: str) -> Future:
        """Recognizer ``~load_model`` (dmp_recognition/LoadModel)."""
        from dmp_recognition.srv import LoadModel

        return self._call(
            "load_model",
            LoadModel,
            (str(path),),
            self.ros.load_model_timeout,
            lambda r: (r.success, r.message, {"applied": bool(r.applied), "behaviours": list(r.behaviours)}),
        )
