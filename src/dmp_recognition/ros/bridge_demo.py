"""The demo's motion source (launch/demo.launch): the VZ4000 device simulator streaming test trials.

Without ``--trials`` the test split of the generated reaching set (:func:`generate_reaching`, the set the shipped
model ``test/data/model_reaching`` was trained on) is written once into a cache folder (``$ROS_HOME/
dmp_recognition/reaching_<seed>_test``, classes interleaved so that every behaviour shows up early) and streamed.
Every other argument goes to the simulator's command line (``dmp_recognition.mocap.simulator``, see
``scripts/vz4000_sim --help``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import cast

EXIT_USAGE = 2


def cache_root() -> Path:
    """``$ROS_HOME/dmp_recognition`` (``~/.ros`` when ROS_HOME is unset)."""
    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "dmp_recognition"


def interleave(trials: list) -> list:
    """Trials reordered round-robin over their (behaviour, object) classes."""
    groups: dict = {}
    for tr in trials:
        groups.setdefault(tr.label, []).append(tr)
    out = []
    while any(groups.values()):
        for key in list(groups):
            if groups[key]:
                out.append(groups[key].pop(0))
    return out


def reaching_test_folder(seed: int = 2010, root: Path | None = None) -> Path:
    """Folder with the interleaved test split of the generated reaching set (written on first use, atomically)."""
    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.datasets.trials import TrialSet, write_trials

    folder = (root or cache_root()) / f"reaching_{seed}_test"
    if (folder / "manifest.json").is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    ts = generate_reaching(seed=seed)
    test = TrialSet(
        trials=interleave(ts.test),
        objects=ts.objects,
        behaviours=ts.behaviours,
        rate_hz=ts.rate_hz,
        dim=ts.dim,
        description=f"test split of the generated reaching set (seed {seed}), interleaved",
    )
    tmp = Path(tempfile.mkdtemp(prefix=folder.name + ".", dir=folder.parent))
    try:
        write_trials(tmp / "set", test)
        try:
            os.replace(tmp / "set", folder)
        except OSError:
            if not (folder / "manifest.json").is_file():  # another process won the race otherwise
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def wait_for_services_xmlrpc(names: list, timeout_s: float, poll_s: float = 0.1) -> None:
    """Wait until the ROS master knows every service in ``names``, asking it over XML-RPC.

    rospy is deliberately not initialised in the simulator's process: its threads measurably slowed the
    simulator's frame timing (41 instead of 60 Hz at speed 2 on 2 cores). Raises ``TimeoutError``.
    """
    import time
    import xmlrpc.client

    master = xmlrpc.client.ServerProxy(os.environ.get("ROS_MASTER_URI", "http://localhost:11311"))
    deadline = time.monotonic() + timeout_s
    for name in names:
        while True:
            try:
                code, _, _ = cast(tuple, master.lookupService("/vz4000_sim_wait", name))  # (code, msg, uri)
            except OSError:
                code = 0
            if code == 1:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"service {name} did not appear within {timeout_s:g} s")
            time.sleep(poll_s)


def main(argv: list | None = None) -> int:
    """Entry point: ``[--trials DIR] [--seed N] SIMULATOR ARGS...``; returns the simulator's exit code."""
    p = argparse.ArgumentParser(prog="bridge_demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", default="", help="trial folder to stream (default: the generated reaching test split)")
    p.add_argument("--seed", type=int, default=2010, help="seed of the generated reaching set")
    p.add_argument(
        "--wait-for",
        action="append",
        default=[],
        help="ROS service to wait for before streaming (repeatable), e.g. /recognizer/reset",
    )
    p.add_argument("--wait-timeout", type=float, default=60.0, help="seconds to wait for those services")
    args, rest = p.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    from dmp_recognition.mocap import simulator

    if args.wait_for:  # stream only once the consumers are up, so that the first trial is seen whole
        wait_for_services_xmlrpc(args.wait_for, args.wait_timeout)

    folder = args.trials or str(reaching_test_folder(args.seed))
    return int(simulator.main([folder, *rest]) or 0)
