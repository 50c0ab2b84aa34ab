"""Exception classes of the motion-capture package (each carries a message meant for the operator)."""

from __future__ import annotations

from dmp_recognition import schema

MULTICAST_ROUTE_FIX = "sudo ip route add 224.0.0.0/4 dev lo"


class MocapError(Exception):
    """Base class of all errors raised by :mod:`dmp_recognition.mocap`."""


class ConfigError(MocapError, schema.ConfigError):
    """The driver / simulator configuration (YAML or command line) is invalid: one line naming the key.

    ``ConfigError(key, reason)`` reads ``key: reason``; ``ConfigError(message)`` has no key. It is a
    :class:`dmp_recognition.schema.ConfigError`, so :func:`~dmp_recognition.schema.exit_on_config_error`
    turns it into ``prog: error: key: reason`` and exit code 2.
    """

    def __init__(self, key_or_message: str, reason: str | None = None) -> None:
        if reason is None:
            super().__init__("", key_or_message)
        else:
            super().__init__(key_or_message, reason)


class FramingError(MocapError, ValueError):
    """A line or datagram does not follow its framing (the parser counts it and resynchronises).

    ``kind`` names the problem for the per-kind counters (``wrong_size``, ``non_finite``, ``bad_id``, ...).
    """

    def __init__(self, message: str, kind: str = "malformed") -> None:
        super().__init__(message)
        self.kind = kind


class TransportError(MocapError, OSError):
    """The transport (serial port, TCP connection, UDP socket) failed or was lost."""


class LcmOpenError(MocapError, RuntimeError):
    """LCM could not open its URL (bad URL, or no multicast route for udpm://)."""


class SimulatorError(MocapError, RuntimeError):
    """The device simulator cannot stream the given trials with the given options."""


class LogToolError(MocapError, ValueError):
    """An LCM log cannot be read or converted into trials."""
