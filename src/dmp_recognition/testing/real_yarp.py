"""A local robot made of real YARP programs, for checking the YARP backend (and the fake) against the real thing
where YARP is installed: ``yarpserver``, one ``yarpdev`` per controlboard (``deviceBundler`` of
``controlBoard_nws_yarp`` over ``fakeMotionControl``, with the iCub simulator's joint limits) and ``yarp read``
standing in for the face (a plain reader, as with the simulator). Everything runs in a temporary YARP
configuration folder with its own name-server port, so the user's own YARP network is not touched::

    python -m dmp_recognition.testing.real_yarp --robot /icubSim   # prints the yarp.conf to use; Ctrl-C stops

The executables are looked up in ``$YARP_BIN`` (a folder), else on ``PATH``; a YARP build tree also needs
``YARP_DATA_DIRS=<build>/share/yarp`` so that yarpdev finds its plugins. Observed on YARP 3.12.3: yarpserver
registers itself and every port on the machine's network address even when asked for 127.0.0.1 (and rewrites
yarp.conf with it), so clients must take the address from the conf file or the name server, never assume loopback.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from dmp_recognition.local_ports import free_port_block
from dmp_recognition.robot.errors import YarpError
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG
from dmp_recognition.robot.yarp_text import NameServerClient, TextConnection, read_yarp_conf
from dmp_recognition.testing.fake_yarp import yarp_section

EXECUTABLES = ("yarpserver", "yarpdev", "yarp")
PARTS = ("head", "right_arm")
YARP_PORT_SPAN = 40  # the name server's port and the ports it hands its registrations


class YarpNotInstalled(RuntimeError):
    """The YARP executables are not found."""


def find_yarp() -> dict | None:
    """Paths of ``yarpserver``, ``yarpdev`` and ``yarp`` (``$YARP_BIN`` first, then ``PATH``), or None when one
    is missing."""
    folder = os.environ.get("YARP_BIN", "")
    found = {}
    for exe in EXECUTABLES:
        path = shutil.which(exe, path=folder) if folder else None
        found[exe] = path or shutil.which(exe)
    return found if all(found.values()) else None


def _device_ini(robot: str, part: str) -> str:
    lo = " ".join(f"{a:g}" for a, _ in DEFAULT_LIMITS_DEG[part])
    hi = " ".join(f"{b:g}" for _, b in DEFAULT_LIMITS_DEG[part])
    return (
        "device deviceBundler\nwrapper_device controlBoard_nws_yarp\nattached_device fakeMotionControl\n"
        f"name {robot}/{part}\n[GENERAL]\nJoints {len(DEFAULT_LIMITS_DEG[part])}\n"
        f"[LIMITS]\nMax ({hi})\nMin ({lo})\n"
    )


class LocalYarpRobot:
    """yarpserver + controlboards + a face reader, started at construction and stopped by :meth:`close`.

    Parameters
    ----------
    robot : str (default: "/icubSim")
        Port prefix.
    start_timeout : float (default: 20.0)
        Seconds to wait for each program to come up (name server answering, port registered).
    home : dict, optional
        Positions (degrees) per part sent with ``set poss`` once the boards are up (fakeMotionControl starts at
        0, outside the arm's limits).
    """

    def __init__(self, robot: str = "/icubSim", start_timeout: float = 20.0, home: dict | None = None) -> None:
        exes = find_yarp()
        if exes is None:
            raise YarpNotInstalled(
                "yarpserver, yarpdev and yarp not found (set YARP_BIN to the folder holding them, and "
                "YARP_DATA_DIRS=<build>/share/yarp for a build tree)"
            )
        self.exes, self.robot, self.start_timeout = exes, robot, float(start_timeout)
        self.dir = Path(tempfile.mkdtemp(prefix="dmp_yarp_"))
        self.conf_dir = self.dir / "conf"
        self.conf_dir.mkdir()
        self.env = {**os.environ, "YARP_CONFIG_HOME": str(self.conf_dir), "YARP_NAMESPACE": "/root"}
        self.env.pop("YARP_CONF", None)
        # yarpserver hands its registrations the ports after its own (P + 1, P + 2, ...); one of them taken by a client
        # socket makes yarpdev fail with "address conflict", hence a block below the ephemeral range
        self.port = free_port_block(YARP_PORT_SPAN)
        (self.conf_dir / "yarp.conf").write_text(f"127.0.0.1 {self.port} yarp\n")
        self.procs: dict[str, subprocess.Popen] = {}
        try:
            self.start_name_server()
            for part in PARTS:
                ini = self.dir / f"{part}.ini"
                ini.write_text(_device_ini(robot, part))
                self._spawn(part, [exes["yarpdev"], "--from", str(ini)])
                self.wait_registered(f"{robot}/{part}/rpc:i")
            self._spawn("face", [exes["yarp"], "read", f"{robot}/face/emotions/in"])
            self.wait_registered(f"{robot}/face/emotions/in")
            for part, pos in (home or {}).items():
                self.rpc(f"{robot}/{part}/rpc:i", "set poss (" + " ".join(f"{float(v):.6f}" for v in pos) + ")")
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ processes
    def _spawn(self, key: str, argv: list) -> None:
        log = open(self.dir / f"{key}.log", "wb")  # noqa: SIM115 (kept open for the process's lifetime)
        self.procs[key] = subprocess.Popen(
            argv, cwd=self.dir, env=self.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
        log.close()

    def log(self, key: str) -> str:
        """The output of one program (``name_server``, ``head``, ``right_arm``, ``face``)."""
        try:
            return (self.dir / f"{key}.log").read_bytes().replace(b"\0", b"").decode(errors="replace")
        except OSError:
            return ""

    def start_name_server(self) -> None:
        """Start yarpserver on this robot's port and wait until it answers (registrations start empty)."""
        self._spawn("name_server", [self.exes["yarpserver"], "--write", "--socket", str(self.port)])
        self._until(lambda: self.name_server().query("/root"), "the name server")

    def stop_name_server(self) -> None:
        """Kill yarpserver (SIGKILL: every registration is lost)."""
        self._stop("name_server", signal.SIGKILL)

    def _stop(self, key: str, sig=signal.SIGTERM) -> None:
        p = self.procs.pop(key, None)
        if p is None or p.poll() is not None:
            return
        p.send_signal(sig)
        try:
            p.wait(5.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5.0)

    def close(self) -> None:
        """Stop every program and remove the temporary folder."""
        for key in ("face", *reversed(PARTS), "name_server"):
            self._stop(key)
        for key in list(self.procs):
            self._stop(key)
        shutil.rmtree(self.dir, ignore_errors=True)

    # ------------------------------------------------------------------ clients
    @property
    def address(self) -> tuple:
        """(host, port) of the name server as its conf file says (yarpserver rewrites it with its own address)."""
        return read_yarp_conf(self.conf_dir / "yarp.conf")

    def name_server(self, client: str = "/dmp_recognition/real_yarp") -> NameServerClient:
        """A name-server client for this robot."""
        host, port = self.address
        return NameServerClient(host, port, client, 2.0)

    def connect(self, port: str, client: str, ack: bool = False, timeout: float = 2.0) -> TextConnection:
        """An open text connection to ``port`` under the sender name ``client``."""
        return TextConnection(self.name_server(client).query(port), client, timeout, timeout, ack=ack).open()

    def rpc(self, port: str, text: str, client: str = "/dmp_recognition/real_yarp/rpc") -> str:
        """One RPC on a fresh connection; the reply line."""
        c = self.connect(port, client)
        try:
            return c.rpc(text)
        finally:
            c.close()

    def wait_registered(self, port: str) -> None:
        """Wait until ``port`` is registered and accepts a connection."""

        def ready():
            self.connect(port, "/dmp_recognition/real_yarp/probe").close()
            return True

        self._until(ready, port)

    def _until(self, probe, what: str) -> None:
        deadline = time.monotonic() + self.start_timeout
        last: Exception | None = None
        while time.monotonic() < deadline:
            dead = [k for k, p in self.procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f"{dead[0]} exited while waiting for {what}:\n{self.log(dead[0])[-2000:]}")
            try:
                if probe():
                    return
            except (YarpError, OSError) as e:
                last = e
            time.sleep(0.1)
        raise RuntimeError(f"{what} not up after {self.start_timeout} s ({last})")

    def yarp_config(self, **overrides) -> dict:
        """``yarp:`` section of config/icub.yaml for this robot (the name server from its conf file), as
        :meth:`~dmp_recognition.testing.fake_yarp.FakeICub.yarp_config`."""
        host, port = self.address
        return yarp_section(self.robot, host, port, **overrides)


def main(argv=None) -> int:
    """Run a local YARP robot until Ctrl-C."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="/icubSim", help="port prefix (default /icubSim)")
    args = p.parse_args(argv)
    try:
        robot = LocalYarpRobot(args.robot)
    except (YarpNotInstalled, RuntimeError) as e:
        print(f"real_yarp: error: {e}")
        return 2
    host, port = robot.address
    print(f"name server {host} {port} (YARP_CONFIG_HOME={robot.conf_dir}); Ctrl-C stops", flush=True)
    try:
        while all(proc.poll() is None for proc in robot.procs.values()):
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        robot.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
