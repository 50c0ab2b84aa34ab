#!/usr/bin/env python3
"""Regenerate the shipped LCM log test/data/vz4000_reaching.lcmlog, its JSON sidecar and its rosbag.

Pipeline (real time, about a minute): a dozen test-split trials of the generated reaching experiment
(dmp_recognition.datasets.reaching.generate_reaching, two per class, classes interleaved) ->
VZ4000 simulator (KU ASCII over TCP, 30 Hz) -> VZ4000 driver -> LCM (a private udpm URL, ttl=0) ->
lcm-logger (the lcm wheel's binary). The simulator's trial events are recorded on VZ4000_SIM_TRIALS too.
The sidecar gives, per trial, its labels and the sequence-number / host-time / device-time range of its frames
in the log, so a replay test (e.g. the ROS rostest) can check each episode's decision against the label.

Usage: source tools/env.sh && python tools/make_test_log.py [--out test/data] [--per-class 2] [--seed 2010]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NAME = "vz4000_reaching"
MAX_BYTES = 1_000_000


def pick_trials(per_class: int, seed: int):
    """``per_class`` test-split trials of every class, interleaved (R_LO, R_RO, D_LO, ..., then again)."""
    try:
        from dmp_recognition.datasets.reaching import generate_reaching
    except ImportError:
        generate_reaching = None
    if generate_reaching is not None:
        full = generate_reaching(seed=seed)
        source = {
            "generator": "dmp_recognition.datasets.reaching.generate_reaching",
            "seed": seed,
            "split": "test",
            "generator_metadata": full.generator,
        }
        pool = full.test
    else:  # fallback: the mocap package's own straight reaches
        from dmp_recognition.testing.synthetic import synthetic_trials

        full = synthetic_trials(n_per_class=per_class, seed=seed)
        source = {"generator": "dmp_recognition.testing.synthetic.synthetic_trials", "seed": seed, "split": "test"}
        pool = full.trials
    by_class: dict = {}
    for tr in pool:
        by_class.setdefault(tr.label, []).append(tr)
    classes = [(b, o) for b in full.behaviours for o in full.objects]
    chosen = []
    for r in range(per_class):
        for c in classes:
            if len(by_class.get(c, [])) <= r:
                raise SystemExit(f"not enough test trials of class {c}")
            chosen.append(by_class[c][r])
    from dmp_recognition.datasets.trials import TrialSet

    ts = TrialSet(
        trials=chosen,
        objects=list(full.objects),
        behaviours=list(full.behaviours),
        rate_hz=full.rate_hz,
        dim=3,
        description=full.description,
        generator=full.generator,
    )
    source["trial_ids"] = [tr.trial_id for tr in chosen]
    return ts, source


def frame_ranges(log_path: Path, events: list, trials: list) -> list:
    """Per trial: the logged frames whose device time lies in the trial's [first, last] frame device times."""
    from dmp_recognition.mocap.logtools import read_marker_log

    log = read_marker_log(log_path)
    out = []
    starts = {e["trial_index"]: e for e in events if e["event"] == "start"}
    ends = {e["trial_index"]: e for e in events if e["event"] == "end"}
    for i, tr in enumerate(trials):
        if i not in starts or i not in ends:
            raise SystemExit(f"trial {i} has no start/end event in the log")
        d0, d1 = starts[i]["device_time"], ends[i]["device_time"]
        sel = np.flatnonzero((log.device_time >= d0 - 1e-6) & (log.device_time <= d1 + 1e-6))
        if sel.size == 0:
            raise SystemExit(f"no logged frame of trial {i}")
        entry = {
            "index": i,
            "trial_id": tr.trial_id,
            "behaviour": tr.behaviour,
            "object": tr.object,
            "first_sequence": int(log.sequence[sel[0]]),
            "last_sequence": int(log.sequence[sel[-1]]),
            "first_utime": int(log.utime[sel[0]]),
            "last_utime": int(log.utime[sel[-1]]),
            "device_time_start": float(d0),
            "device_time_end": float(d1),
            "num_frames_sent": int(starts[i]["num_frames"]),
            "num_frames_logged": int(sel.size),
        }
        for key in ("motion_start_time", "motion_end_time"):
            if key in tr.meta:
                entry[key.replace("_time", "_device_time")] = float(d0 + tr.meta[key])
        out.append(entry)
    return out, log


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(ROOT / "test" / "data"), help="output folder")
    p.add_argument("--per-class", type=int, default=2, help="trials per class (6 classes)")
    p.add_argument("--seed", type=int, default=2010, help="generator seed")
    p.add_argument("--rest", type=float, default=1.0, help="rest between trials, s")
    args = p.parse_args(argv)

    from dmp_recognition.mocap.config import load_config
    from dmp_recognition.mocap.driver import Vz4000Driver
    from dmp_recognition.mocap.lcm_io import open_lcm
    from dmp_recognition.mocap.logtools import LcmLoggerProcess, read_sim_events
    from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
    from dmp_recognition.testing.mocap import unique_lcm_url

    ts, source = pick_trials(args.per_class, args.seed)
    url = unique_lcm_url()
    cfg = load_config(
        overrides={
            "transport": {"kind": "tcp"},
            "framing": {"kind": "ascii"},
            "lcm": {"url": url},
            "status": {"stdout_interval_s": 10.0},
        }
    )
    opts = SimOptions(rest_s=args.rest, seed=args.seed, wait_for_client=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="vz4000_log_"))
    log_tmp = tmp / f"{NAME}.lcmlog"
    events_lc = open_lcm(url)
    logger = LcmLoggerProcess(url, log_tmp).start()
    sim = Vz4000Simulator(ts, config=cfg, mode="tcp", port=0, options=opts, events_lcm=events_lc)
    try:
        sim.start()
        cfg.transport.tcp_port = sim.port
        driver = Vz4000Driver(cfg).start()
        print(f"streaming {len(ts.trials)} trials over tcp://127.0.0.1:{sim.port} -> LCM {url} -> {log_tmp}")
        sim.wait_done(timeout_s=600)
        time.sleep(0.5)
        driver.stop()
        counters = driver.counters()
    finally:
        sim.stop()
        logger.stop()
    events = read_sim_events(log_tmp)
    trials, log = frame_ranges(log_tmp, events, ts.trials)
    size = log_tmp.stat().st_size
    if size > MAX_BYTES:
        raise SystemExit(f"log is {size} bytes (limit {MAX_BYTES}); use fewer trials")
    final = out / f"{NAME}.lcmlog"
    shutil.copyfile(log_tmp, final)
    shutil.rmtree(tmp, ignore_errors=True)
    sidecar = {
        "log": final.name,
        "description": "VZ4000 simulator -> driver -> lcm-logger recording of generated reaching trials "
        "(made by tools/make_test_log.py)",
        "config": "config/vz4000.yaml",
        "channels": {
            "frames": cfg.lcm.frames_channel,
            "status": cfg.lcm.status_channel,
            "sim_events": cfg.lcm.sim_events_channel,
        },
        "markers": {m.name: [m.tcm, m.led] for m in cfg.markers},
        "units": "m",
        "frame_id": cfg.calibration.frame_id,
        "source": source,
        "simulator": {
            "mode": "tcp",
            "framing": "ascii",
            "rate_hz": sim.rate_hz,
            "rest_s": opts.rest_s,
            "transition_s": opts.transition_s,
            "rest_noise_mm": opts.rest_noise_mm,
            "noise_mm": opts.noise_mm,
            "seed": opts.seed,
        },
        "driver_counters": counters,
        "num_frames": len(log),
        "bytes": size,
        "trials": trials,
    }
    (out / f"{NAME}.json").write_text(json.dumps(sidecar, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {final} ({size} bytes, {len(log)} frames) and {out / (NAME + '.json')}")
    try:  # the same frames as a rosbag of dmp_recognition/MarkerFrame (recognizer_bag.test)
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from lcm_log_to_bag import convert

        print(f"wrote {out / (NAME + '.bag')} ({convert(final, out / (NAME + '.bag'))} frames)")
    except ImportError as exc:  # no ROS (rosbag, messages) on this machine
        print(f"rosbag not written ({exc}); run tools/lcm_log_to_bag.py where ROS is installed")
    for t in trials:
        print(
            f"  {t['index']:2d} {t['trial_id']:10s} {t['behaviour']} {t['object']}  seq {t['first_sequence']}"
            f"..{t['last_sequence']}  ({t['num_frames_logged']}/{t['num_frames_sent']} frames)"
        )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    os.chdir(ROOT)
    sys.exit(main())
