"""The demo on simulated hardware (what ``make demo`` runs): the device simulator streams held-out test trials
one after another, the VZ4000 driver publishes them on LCM, the recognizer node decides, the mock iCub reacts;
each trial's true and decided action, decision time, % of the motion and the robot's reaction are printed,
then the summary.

Examples::

    python -m dmp_recognition.cli.demo                    # about a dozen trials covering all six classes
    python -m dmp_recognition.cli.demo --all              # every test trial
    python -m dmp_recognition.cli.demo --console          # the operator console instead of the printout
    python -m dmp_recognition.cli.demo --log test/data/vz4000_reaching.lcmlog      # a recorded LCM log
    python -m dmp_recognition.cli.demo --recommended      # the recommended mode of docs/comparison/report.md
    python -m dmp_recognition.cli.demo --recommended --unknown L   # library without L: L trials end REJECTED
    python -m dmp_recognition.cli.demo --source udp://0.0.0.0:9090 --framing astrobee  # real VZ4000 relay
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[3] / "test" / "data"  # the package's shipped models and rest checks
DEPLOYED = "models/reaching_deployed"  # the shipped deployed recognizer (tools/make_test_models.py --deployed)
RECOMMENDED_UPSILON = 1.035
RECOMMENDED_PARAMS = "horizon: 3, leads: all, integrator: midpoint, tempos: [0.75, 1.0, 1.33], tempo_pooling: shared"


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the demo CLI."""
    p = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trials", type=int, default=12, help="test trials to stream (default: 12, all six classes)")
    p.add_argument("--all", action="store_true", help="stream every held-out test trial (120)")
    p.add_argument("--model", help="behaviour library (default: the shipped deployed recognizer "
                                   "models/reaching_deployed in its configuration; without it "
                                   "build/models/reaching_paper, trained if missing)")
    p.add_argument("--mode", help="recognizer mode (default: the deployed configuration's, else paper)")
    p.add_argument("--upsilon", type=float, help="decision threshold (default: the deployed configuration's, else 1.9)")
    p.add_argument("--mode-params", help='YAML mapping of the mode\'s parameters, e.g. "{horizon: 3}"')
    p.add_argument("--recommended", action="store_true",
                   help="the recommended mode (docs/comparison/report.md): reanchored, horizon 3, midpoint steps, "
                        f"a shared tempo, threshold {RECOMMENDED_UPSILON}, the fine-tuned library "
                        "test/data/model_reaching_ft, the rest check")
    p.add_argument("--unknown", choices=("L",),
                   help="with --recommended: the library without this behaviour (test/data/model_reaching_ft_RD) "
                        "and its rest check, so its trials are an unknown action")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default: 1.0)")
    p.add_argument("--rest", type=float, default=4.0,
                   help="rest between trials, s (default: 4, so that each robot reaction completes)")
    p.add_argument("--console", action="store_true", help="open the operator console instead of printing")
    p.add_argument("--log", help="replay this recorded LCM log instead of the simulator")
    p.add_argument("--source", help="real hardware: VZ4000 relay address (udp://, tcp://, serial device)")
    p.add_argument("--framing", default="astrobee", help="real hardware framing: astrobee | ascii")
    p.add_argument("--robot-backend", default="mock", help="real hardware robot backend: mock | yarp | ros")
    p.add_argument("--timeout", type=float, help="give up after this many seconds")
    return p


def main(argv: list | None = None) -> int:
    """Entry point."""
    p = build_parser()
    a = p.parse_args(argv)
    from dmp_recognition.ros.demo import run_demo

    mode, upsilon, model, mode_params = a.mode, a.upsilon, a.model, a.mode_params
    if a.unknown and not a.recommended:
        p.error("--unknown needs --recommended")
    if a.recommended:
        suffix = "_RD" if a.unknown else ""
        mode, upsilon = "reanchored", RECOMMENDED_UPSILON
        model = model or str(DATA / f"model_reaching_ft{suffix}")
        mode_params = mode_params or (f"{{{RECOMMENDED_PARAMS}, rest_check: "
                                      f"{DATA / f'rest_check_reaching{suffix}.json'}}}")
    from dmp_recognition.paths import share_path
    from dmp_recognition.recognition.deployment import Deployment, is_deployment

    if not (a.recommended or model or mode) and is_deployment(share_path(DEPLOYED)):  # the shipped deployment
        conf = Deployment.load(share_path(DEPLOYED)).node_parameters()
        model, mode, upsilon = conf["model_path"], conf["mode"], conf["upsilon"] if upsilon is None else upsilon
        mode_params = mode_params or json.dumps(conf["mode_params"])
    mode, upsilon = mode or "paper", 1.9 if upsilon is None else upsilon
    hardware = ({"source": a.source, "framing": a.framing, "robot_backend": a.robot_backend} if a.source else None)
    return run_demo(trials=a.trials, all_trials=a.all, model=model, mode=mode, upsilon=upsilon,
                    speed=a.speed, console=a.console, log=a.log, hardware=hardware, timeout=a.timeout,
                    rest=a.rest, mode_params=mode_params)


if __name__ == "__main__":
    from dmp_recognition.cli.common import run_cli

    sys.exit(run_cli(main))
