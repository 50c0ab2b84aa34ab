"""VZ4000 motion capture: framing, frame hygiene, transports, LCM driver, device simulator and LCM log tools.

Data flows one way::

    transport (serial / TCP client / UDP listener)  ->  framing (bytes -> RawFrame, mm, device axes)
      ->  processing (names, mm -> m, calibration, repeats, half updates, jump gate, time unwrap)
      ->  LCM publisher (dmp_recognition_lcm.marker_frame_t, driver_status_t)

Modules: :mod:`.framing` (pure, bytes only), :mod:`.config` (YAML), :mod:`.processing`, :mod:`.transports`,
:mod:`.lcm_io` (the only place besides the driver/simulator/log tools that imports ``lcm``), :mod:`.driver`,
:mod:`.diagnosis` (what is wrong and what to do), :mod:`.serial_pump` (the serial reader process),
:mod:`.simulator`, :mod:`.logtools`. Test helpers and synthetic trials: :mod:`dmp_recognition.testing.mocap`,
:mod:`dmp_recognition.testing.synthetic`.
Nothing here is imported by the core library.
"""

from dmp_recognition.mocap.errors import (
    ConfigError,
    FramingError,
    LcmOpenError,
    LogToolError,
    MocapError,
    SimulatorError,
    TransportError,
)

__all__ = [
    "ConfigError",
    "FramingError",
    "LcmOpenError",
    "LogToolError",
    "MocapError",
    "SimulatorError",
    "TransportError",
]
