"""Serial reader process: copies a serial device's bytes into a pipe with a large buffer, and nothing else.

A serial port (or pseudo-terminal) buffers only 4 to 16 kB in the kernel: 0.05 to 0.2 s of ASCII frames at
1 kHz. A reader thread inside the driver shares the interpreter lock with parsing and publishing, so when the
machine is loaded and the driver's processing thread is descheduled while holding that lock, the reader
cannot run either and the tty buffer overflows (the serial path lost 11 % of frames at 1 kHz under CPU load,
the UDP path, whose socket buffer holds 2 MB, none). This process holds no such lock: it sleeps in ``select``
and copies what arrives into its stdout pipe, enlarged to ``PIPE_BYTES`` (1 MiB, about 10 s at 1 kHz), at a
raised priority where it is permitted (``transport.serial.reader_nice``).

Protocol on stdout: one byte ``READY`` once the port is open, then the device's bytes unchanged. On any error
one line goes to stderr and the process exits with code 1; it also exits when its parent is gone.

Usage (started by :class:`dmp_recognition.mocap.transports.SerialPort` as ``python -I serial_pump.py``, so
that it imports nothing but pyserial): ``python -I serial_pump.py PORT BAUDRATE [NICE]``. Standard library and
pyserial only: keep it so.
"""

from __future__ import annotations

import fcntl
import os
import select
import signal
import sys

READY = b"R"
PIPE_BYTES = 1 << 20
F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
CHUNK_BYTES = 65536
PARENT_CHECK_S = 0.5


def _enlarge_pipe(fd: int, size: int = PIPE_BYTES) -> int:
    """Grow the pipe behind ``fd`` to ``size`` bytes (or the largest allowed); returns the size obtained."""
    for s in (size, size // 2, size // 4, 65536):
        try:
            return fcntl.fcntl(fd, F_SETPIPE_SZ, s)
        except OSError:
            continue
    return 0


def pump(port: str, baudrate: int, out_fd: int = 1, nice: int = 0) -> int:
    """Open ``port`` at ``baudrate`` bit/s and copy its bytes to ``out_fd`` until an error; returns the exit code.

    ``nice`` is added to the process's nice value first (negative: higher priority; needs CAP_SYS_NICE, else a
    note on stderr and normal priority).
    """
    import serial

    parent = os.getppid()
    if nice:
        try:  # a mostly sleeping copy loop: raising it costs nothing and keeps the tty buffer drained under load
            os.nice(nice)
        except OSError as exc:
            print(f"note: serial reader stays at normal priority ({exc.strerror})", file=sys.stderr, flush=True)
    _enlarge_pipe(out_fd)
    try:
        ser = serial.Serial(port, baudrate=baudrate, timeout=0)
        fd = ser.fileno()
    except (serial.SerialException, ValueError, OSError) as exc:
        print(f"cannot open serial port {port}: {exc}", file=sys.stderr, flush=True)
        return 1
    try:
        os.write(out_fd, READY)
        while True:
            r, _, _ = select.select([fd], [], [], PARENT_CHECK_S)
            if not r:
                if os.getppid() != parent:
                    return 0
                continue
            data = os.read(fd, CHUNK_BYTES)
            if not data:
                print(
                    f"serial port {port} reported data but returned none (disconnected?)", file=sys.stderr, flush=True
                )
                return 1
            view = memoryview(data)
            while view:
                view = view[os.write(out_fd, view) :]
    except BrokenPipeError:
        return 0
    except OSError as exc:
        print(f"serial port {port} lost: {exc}", file=sys.stderr, flush=True)
        return 1
    finally:
        ser.close()


def main(argv: list | None = None) -> int:
    """Entry point: ``PORT BAUDRATE [NICE]``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the driver stops us itself
    args = sys.argv[1:] if argv is None else argv
    try:
        port, baud, nice = args[0], int(args[1]), int(args[2]) if len(args) > 2 else 0
        if len(args) > 3:
            raise ValueError
    except (IndexError, ValueError):
        print("usage: serial_pump.py PORT BAUDRATE [NICE]", file=sys.stderr)
        return 2
    return pump(port, baud, nice=nice)


if __name__ == "__main__":
    sys.exit(main())
