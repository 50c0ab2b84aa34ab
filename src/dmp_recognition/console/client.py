"""The console's view of the running stack: commands that never block the caller, with timeouts.

:class:`StackClient` is what the dispatcher and the app use. :class:`~dmp_recognition.console.ros_client.RosClient`
implements it over rospy; :class:`~dmp_recognition.testing.console_fake.FakeStackClient` in memory (tests, ``--fake``).
Every command returns a :class:`concurrent.futures.Future` of :class:`CallResult` at once; the call runs in its
own daemon thread (a stuck service never delays another command, e.g. an e-stop), and the future resolves
with a failure when the service does not answer within the timeout.
"""

from __future__ import annotations

import abc
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field


class CallFailed(RuntimeError):
    """A service call could not be made or was refused; the message says why (shown to the operator)."""


@dataclass
class CallResult:
    """Outcome of one service call.

    Attributes
    ----------
    ok : bool
        True when the service answered with success.
    message : str
        The service's message, or why the call failed.
    service : str
        Resolved service name.
    seconds : float
        Time from the request to the answer (or to the failure), s.
    data : dict
        Extra fields of the response (``applied``, ``behaviours``, ...).
    """

    ok: bool
    message: str
    service: str
    seconds: float = 0.0
    data: dict = field(default_factory=dict)


def call_in_thread(fn: Callable[[], tuple], service: str, timeout_s: float) -> Future:
    """Run ``fn() -> (ok, message, data)`` in a daemon thread; the future resolves within ``timeout_s``.

    ``fn`` raising :class:`CallFailed` (or anything else) resolves the future with ``ok=False`` and the message;
    no answer within ``timeout_s`` seconds resolves it with ``ok=False, message="no answer within ... s"`` (the
    thread is left to finish on its own).
    """
    fut: Future = Future()
    lock = threading.Lock()
    t0 = time.monotonic()

    def resolve(result: CallResult) -> None:
        with lock:
            if not fut.done():
                fut.set_result(result)

    def run() -> None:
        try:
            ok, message, data = fn()
            resolve(CallResult(bool(ok), str(message), service, time.monotonic() - t0, dict(data or {})))
        except CallFailed as exc:
            resolve(CallResult(False, str(exc), service, time.monotonic() - t0))
        except Exception as exc:  # noqa: BLE001 - any failure of a call is reported to the operator, not raised
            resolve(CallResult(False, f"{type(exc).__name__}: {exc}", service, time.monotonic() - t0))

    def expire() -> None:
        resolve(CallResult(False, f"no answer from {service} within {timeout_s:g} s", service, time.monotonic() - t0))

    timer = threading.Timer(timeout_s, expire)
    timer.daemon = True
    timer.start()
    fut.add_done_callback(lambda _f: timer.cancel())
    threading.Thread(target=run, name=f"call {service}", daemon=True).start()
    return fut


class StackClient(abc.ABC):
    """Connection of the console to the recognizer and the iCub controller.

    ``start(state)`` begins feeding ``state`` (a :class:`~dmp_recognition.console.state.ConsoleState`) with the
    stack's topics and liveness; the commands return a ``Future[CallResult]`` immediately.
    """

    #: resolved service names by command (for messages and tests)
    services: dict = {}

    @abc.abstractmethod
    def start(self, state) -> None:
        """Connect (in the background) and feed ``state``."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Disconnect; never blocks for long."""

    @abc.abstractmethod
    def describe(self) -> str:
        """Where the client is connected (e.g. the master URI)."""

    @abc.abstractmethod
    def arm(self, on: bool) -> Future:
        """Arm (``on=True``) or disarm the robot (controller ``~arm``, std_srvs/SetBool)."""

    @abc.abstractmethod
    def estop(self) -> Future:
        """Latch the e-stop (controller ``~estop``, std_srvs/Trigger)."""

    @abc.abstractmethod
    def reset_estop(self) -> Future:
        """Clear a latched e-stop (controller ``~reset``); the robot stays disarmed until armed."""

    @abc.abstractmethod
    def reset_episode(self) -> Future:
        """End the running episode and forget the motion history (recognizer ``~reset``)."""

    @abc.abstractmethod
    def set_threshold(self, value: float) -> Future:
        """New Upsilon (>= 1, inf never decides; recognizer ``~set_threshold``)."""

    @abc.abstractmethod
    def load_model(self, path: str) -> Future:
        """Switch the recognizer to the behaviour library in folder ``path`` (recognizer ``~load_model``)."""
