"""Exception classes of the robot layer; every refusal or failure carries a human-readable reason."""

from __future__ import annotations

from dmp_recognition.schema import ConfigError


class RobotError(Exception):
    """Base class of every error raised by :mod:`dmp_recognition.robot`."""


class RobotConfigError(RobotError, ConfigError):
    """A robot, safety or reaction configuration is invalid (one line naming the key and the problem).

    ``RobotConfigError("key.path: reason")`` or ``RobotConfigError("key.path", "reason")``; it is a
    :class:`dmp_recognition.schema.ConfigError`, so CLIs and the node report it and exit 2.
    """

    def __init__(self, key_or_message: str, reason: str | None = None):
        if reason is None:
            ConfigError.__init__(self, "", key_or_message)
        else:
            ConfigError.__init__(self, key_or_message, reason)

    @classmethod
    def from_config_error(cls, e: ConfigError) -> RobotConfigError:
        """The same key and reason as a RobotConfigError."""
        return cls(e.key, e.reason) if e.key else cls(e.reason)


class CommandRefused(RobotError):
    """A command was refused by the safety layer before anything was sent.

    Parameters
    ----------
    reason : str
        Why the command was refused (joint, value and bound, or the state that forbids motion).
    part : str, optional
        Robot part the command was for (``"head"``, ``"right_arm"``, ``"face"``, ...).
    """

    def __init__(self, reason: str, part: str | None = None):
        super().__init__(reason)
        self.reason = reason
        self.part = part


class LimitViolation(CommandRefused):
    """A joint target or reference speed lies outside the allowed limits (position envelope or speed)."""


class NotArmed(CommandRefused):
    """Motion was requested while the controller is disarmed."""


class EStopLatched(CommandRefused):
    """Motion was requested while the emergency stop is latched (reset, then arm again)."""


class ActuatorBusy(CommandRefused):
    """The actuator is owned by another component (one owner per actuator)."""


class BackendError(RobotError):
    """The robot backend failed to execute a command or to answer a query."""


class BackendUnavailable(BackendError):
    """The backend does not answer (timeout, closed connection, simulated fault)."""


class ControlModeError(BackendError):
    """A joint is not in (and could not be put into) position control mode."""


class UnsupportedCommand(BackendError):
    """The backend has no such capability (e.g. a gaze controller on a backend without one)."""


class YarpError(BackendError):
    """Base class of errors of the YARP text-protocol client."""


class YarpTimeout(YarpError, BackendUnavailable):
    """A YARP peer did not answer within the socket timeout."""


class YarpConnectionClosed(YarpError, BackendUnavailable):
    """The YARP peer closed the connection (or it could not be opened)."""


class YarpPortNotFound(YarpError, BackendUnavailable):
    """The name server does not know the requested port."""


class YarpCommandFailed(YarpError):
    """A YARP RPC answered ``[fail]`` (or another non-success status) to a command."""


class YarpNak(YarpCommandFailed):
    """A port answered ``[nak]``: it does not understand the classic text vocabulary (YARP 4 ``nws`` ports?)."""


class YarpProtocolError(YarpError):
    """A reply did not follow the documented YARP text protocol."""
