"""The demo on simulated hardware (what ``make demo`` runs): the device simulator streams held-out test trials
one after another, the VZ4000 driver publishes them on LCM, the recognizer node decides, the mock iCub reacts;
each trial's true and decided action, decision time, % of the motion and the robot's reaction are printed,
then the summary. Ctrl-C, SIGTERM or SIGHUP stop the whole stack.

The behaviour library must exist: by default the shipped ``test/data/model_reaching``; a ``--model`` folder
without a model is an error that says how to train one, and ``--train-model`` trains the generated-data library
there (never over an existing model, within ``--timeout``).

Examples::

    python -m dmp_recognition.cli.demo                    # about a dozen trials covering all six classes
    python -m dmp_recognition.cli.demo --all              # every test trial
    python -m dmp_recognition.cli.demo --console          # the operator console instead of the printout
    python -m dmp_recognition.cli.demo --log test/data/vz4000_reaching.lcmlog      # a recorded LCM log
    python -m dmp_recognition.cli.demo --recommended      # the recommended mode of docs/comparison/report.md
    python -m dmp_recognition.cli.demo --recommended --unknown L   # library without L: L trials end REJECTED
    python -m dmp_recognition.cli.demo --source udp://0.0.0.0:9090 --framing astrobee  # real VZ4000 relay
    python -m dmp_recognition.cli.demo --model build/models/mine --train-model   # train a library there first
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from dmp_recognition import paths

DATA = "test/data"  # the package's shipped models and rest checks (relative to the package root)
DEFAULT_MODEL = f"{DATA}/model_reaching"  # paper mode's library (the reproduction's)
DEPLOYED = "models/reaching_deployed"  # the shipped deployed recognizer (tools/make_test_models.py --deployed)
RECOMMENDED_UPSILON = 1.035
RECOMMENDED_PARAMS = "horizon: 3, leads: all, integrator: midpoint, tempos: [0.75, 1.0, 1.33], tempo_pooling: shared"


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the demo CLI."""
    p = argparse.ArgumentParser(
        prog="demo", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--trials", type=int, default=12, help="test trials to stream (default: 12, all six classes)")
    p.add_argument("--all", action="store_true", help="stream every held-out test trial (120)")
    p.add_argument(
        "--model",
        help=f"behaviour library or deployed model folder (default: the shipped deployed "
        f"recognizer {DEPLOYED} in its configuration; with --mode alone: {DEFAULT_MODEL}); "
        "it must exist unless --train-model is given",
    )
    p.add_argument(
        "--train-model",
        action="store_true",
        help="train the generated reaching set's library (paper training) into --model first; refused "
        "when --model already holds a model; counts against --timeout",
    )
    p.add_argument(
        "--mode",
        help="recognizer mode (default: the deployed configuration's; 'fused_reject': the shipped folder's "
        "during-motion reject configuration; 'paper' for the paper's method)",
    )
    p.add_argument("--upsilon", type=float, help="decision threshold (default: the deployed configuration's; else 1.9)")
    p.add_argument("--mode-params", help='YAML mapping of the mode\'s parameters, e.g. "{horizon: 3}"')
    p.add_argument(
        "--recommended",
        action="store_true",
        help="the recommended mode (docs/comparison/report.md): reanchored, horizon 3, midpoint steps, "
        f"a shared tempo, threshold {RECOMMENDED_UPSILON}, the fine-tuned library "
        "test/data/model_reaching_ft, the rest check",
    )
    p.add_argument(
        "--unknown",
        choices=("L",),
        help="with --recommended: the library without this behaviour (test/data/model_reaching_ft_RD) "
        "and its rest check, so its trials are an unknown action",
    )
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default: 1.0)")
    p.add_argument(
        "--rest",
        type=float,
        default=4.0,
        help="rest between trials, s (default: 4; a reaction to a late decision may still run when the "
        "next trial starts: its line waits for the reaction's end)",
    )
    p.add_argument("--console", action="store_true", help="open the operator console instead of printing")
    p.add_argument("--log", help="replay this recorded LCM log instead of the simulator")
    p.add_argument("--source", help="real hardware: VZ4000 relay address (udp://, tcp://, serial device)")
    p.add_argument("--framing", default="astrobee", help="real hardware framing: astrobee | ascii")
    p.add_argument("--robot-backend", default="mock", help="real hardware robot backend: mock | yarp | ros")
    p.add_argument(
        "--timeout", type=float, help="give up after this many seconds, s (training included); with --source: stop then"
    )
    return p


def train_command(model: str) -> list:
    """The command that trains the generated-data behaviour library into ``model``."""
    return ["python", "-m", "dmp_recognition.cli.train", "--generate", "--out", str(model)]


def check_model(model: str) -> Path:
    """The behaviour library folder ``model`` resolved against the package root; ``FileNotFoundError`` (naming
    the path and the command that trains one) when it holds no model."""
    path = paths.share_path(model)
    if not (path / "metadata.json").is_file():
        cmd = " ".join(train_command(model))
        raise FileNotFoundError(
            f"no behaviour library at {path} (no metadata.json); train one there with: {cmd} "
            f"(or add --train-model), or leave out --model for the shipped {DEFAULT_MODEL}"
        )
    from dmp_recognition.dmp.library import BehaviourLibrary

    BehaviourLibrary.load(path)  # ModelFormatError (one line, with the reason) when it is unusable
    return path


def train_model(model: str, timeout: float | None) -> float:
    """Train the generated-data library into ``model`` (must not hold one) within ``timeout`` seconds.

    Returns the seconds spent. On a timeout or a failure nothing is left at ``model``.
    """
    path = paths.share_path(model)
    if (path / "metadata.json").exists():
        raise FileExistsError(
            f"{path} already holds a behaviour library; --train-model never overwrites one: "
            "drop --train-model to use it, or remove the folder first"
        )
    if path.exists() and any(path.iterdir()):
        raise FileExistsError(f"{path} exists and is not empty; --train-model writes only into a new folder")
    cmd = [sys.executable, *train_command(str(path))[1:]]
    print(
        f"training the generated reaching set's library into {path}: {' '.join(train_command(str(path)))}", flush=True
    )
    t0 = time.monotonic()
    try:
        subprocess.run(cmd, check=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        shutil.rmtree(path, ignore_errors=True)
        raise TimeoutError(
            f"training did not finish within --timeout {timeout:g} s; nothing was written to {path}"
        ) from None
    except subprocess.CalledProcessError as exc:
        shutil.rmtree(path, ignore_errors=True)
        raise RuntimeError(f"training failed (exit code {exc.returncode}); nothing was written to {path}") from None
    return time.monotonic() - t0


def main(argv: list | None = None) -> int:
    """Entry point."""
    p = build_parser()
    a = p.parse_args(argv)
    from dmp_recognition.dmp.library import ModelFormatError
    from dmp_recognition.ros.demo import run_demo

    mode, upsilon, model, mode_params = a.mode, a.upsilon, a.model, a.mode_params
    if a.unknown and not a.recommended:
        p.error("--unknown needs --recommended")
    if a.train_model and not a.model:
        p.error(f"--train-model needs --model FOLDER (the default, the shipped {DEFAULT_MODEL}, exists)")
    if a.recommended:
        suffix = "_RD" if a.unknown else ""
        mode, upsilon = "reanchored", RECOMMENDED_UPSILON
        model = model or f"{DATA}/model_reaching_ft{suffix}"
        mode_params = mode_params or (
            f"{{{RECOMMENDED_PARAMS}, rest_check: {paths.share_path(f'{DATA}/rest_check_reaching{suffix}.json')}}}"
        )
    if not (a.recommended or model or a.train_model) and mode in (None, "fused_reject"):
        # the shipped deployed recognizer, as trained (or its during-motion reject configuration)
        from dmp_recognition.recognition.deployment import Deployment, is_deployment

        dep = Deployment.load(paths.share_path(DEPLOYED)) if is_deployment(paths.share_path(DEPLOYED)) else None
        which = dep.which(mode) if dep is not None else None
        if dep is not None and which is not None:
            conf = dep.node_parameters(which)
            model, mode = conf["model_path"], conf["mode"]
            upsilon = conf["upsilon"] if upsilon is None else upsilon
            mode_params = mode_params or json.dumps(conf["mode_params"])
    mode = mode or "paper"
    upsilon = 1.9 if upsilon is None else upsilon
    model = model or DEFAULT_MODEL
    timeout = a.timeout
    try:
        if a.train_model:
            spent = train_model(model, timeout)
            timeout = None if timeout is None else timeout - spent
            if timeout is not None and timeout <= 0:
                raise TimeoutError(
                    f"--timeout {a.timeout:g} s used up by training; the model is at {paths.share_path(model)}"
                )
        model_path = check_model(model)
    except (FileNotFoundError, FileExistsError, TimeoutError, RuntimeError, ModelFormatError) as exc:
        p.exit(2, f"{p.prog}: error: {exc}\n")
    hardware = {"source": a.source, "framing": a.framing, "robot_backend": a.robot_backend} if a.source else None
    return run_demo(
        trials=a.trials,
        all_trials=a.all,
        model=str(model_path),
        mode=mode,
        upsilon=upsilon,
        speed=a.speed,
        console=a.console,
        log=a.log,
        hardware=hardware,
        timeout=timeout,
        rest=a.rest,
        mode_params=mode_params,
    )


if __name__ == "__main__":
    from dmp_recognition.cli.common import run_cli

    sys.exit(run_cli(main))
