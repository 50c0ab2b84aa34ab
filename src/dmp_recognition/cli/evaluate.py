"""Evaluate a trained behaviour library on test trials in any recognizer mode: figures 5-7, table 1, A/E/HM, the
threshold sweep and accuracy forced at 10 %..100 % of the motion, written as report.md + report.json.

Examples::

    python -m dmp_recognition.cli.evaluate --model my_model --data my_trials --mode recommended --out /tmp/eval
    python -m dmp_recognition.cli.evaluate --model build/models/reaching_paper --generate --out /tmp/eval
    python -m dmp_recognition.cli.evaluate --model my_model --data my_trials --mode reanchored \\
        --mode-params '{horizon: 3, integrator: midpoint}' --threshold 1.05 --out /tmp/eval
    python -m dmp_recognition.cli.evaluate --model build/models/lasa_paper --lasa --out /tmp/lasa

With a deployed model folder (written by ``python -m dmp_recognition.cli.train``) the mode defaults to
``deployed``: the folder's configuration (library, mode, parameters, threshold, model files); ``--mode paper``
runs paper mode on its regression-trained library, another mode runs on the deployed configuration's library;
without ``--data`` / ``--generate`` / ``--lasa`` the data the folder was trained on is used (its test split).

    python -m dmp_recognition.cli.evaluate --model my_deployed_model --data my_trials --out /tmp/eval

The stream's rate is the manifest's ``rate_hz`` (checked against the timestamps); the episodes are trimmed with
the speed threshold the model was trained with; the report names the data set from its manifest.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from dmp_recognition.cli import common
from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.evaluation import reproduction as rp


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the evaluation CLI."""
    p = argparse.ArgumentParser(
        prog="evaluate", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--model", required=True, help="model folder (a deployed folder, or metadata.json + weights.pt)")
    common.add_data_arguments(p, required=False)
    common.add_mode_arguments(p)
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def model_configuration(model, mode: str | None, mode_params: str = "", threshold: float | None = None):
    """(library, mode, factory parameters, deployment or None) of ``--model``, ``--mode``, ``--mode-params`` and
    ``--threshold``: a deployed folder gives its configuration for ``deployed`` (the default there) and its
    during-motion reject configuration for ``fused_reject`` (when it has one), the regression-trained library for
    ``paper`` and the deployed configuration's library for the other modes."""
    from dmp_recognition.recognition import deployment as dp

    dep = dp.Deployment.load(model) if dp.is_deployment(model) else None
    if mode is None:
        mode = dp.DEPLOYED if dep is not None else "paper"
    if mode == dp.DEPLOYED or (dep is not None and dep.which(mode) == "reject"):
        if dep is None:
            raise common.OptionError(
                f"--mode deployed needs a deployed model folder; {model} has no "
                f"{dp.DEPLOYMENT_FILE} (train one with python -m dmp_recognition.cli.train)"
            )
        lib, resolved, params = dep.resolve(mode, paths=True)
        _, extra = common.mode_from_arguments(
            argparse.Namespace(mode="paper", mode_params=mode_params, threshold=threshold), None
        )
        params.update(extra)
        return lib, resolved, params, dep
    resolved, params = common.mode_from_arguments(
        argparse.Namespace(mode=mode, mode_params=mode_params, threshold=threshold), model
    )
    lib = dep.resolve(resolved)[0] if dep is not None else BehaviourLibrary.load(model)
    return lib, resolved, params, dep


def data_of_deployment(a, dep) -> None:
    """Without a data option, the data a deployed folder was trained on (its recorded source)."""
    if a.data or a.generate or a.lasa:
        return
    source = dep.spec.data.source if dep is not None else ""
    if source.startswith("--generate"):
        a.generate, a.seed = True, int(source.split()[-1])
    elif source == "--lasa":
        a.lasa = True
    elif source:
        a.data = source
    else:
        raise common.OptionError("give the trials to evaluate: --data DIR, --generate or --lasa")


def main(argv: list | None = None) -> int:
    """Entry point."""
    from dmp_recognition.recognition.factory import make_recognizer
    from dmp_recognition.recognition.modes import MODES

    a = build_parser().parse_args(argv)
    lib, mode, params, dep = model_configuration(a.model, a.mode, a.mode_params, a.threshold)
    data_of_deployment(a, dep)
    ts, trials, name = common.data_from_arguments(a)
    rate = common.check_model_for_data(lib, ts, trials)
    threshold = float(params.pop("threshold", MODES[mode].parameters["threshold"]))
    make_recognizer(lib, mode, rate_hz=rate, threshold=threshold, **params)  # parameter errors before the run
    t0 = time.perf_counter()
    records = rp.evaluate_trials(
        lib,
        trials,
        progress=not a.quiet,
        make_recognizer=lambda lb: make_recognizer(lb, mode, rate_hz=rate, threshold=math.inf, **params),
    )
    report = {
        "command": "python -m dmp_recognition.cli.evaluate " + " ".join(argv or sys.argv[1:]),
        "date": rp.now(),
        "data": f"{name}, {len(trials)} trials at {rate:g} Hz",
        "model": str(a.model),
        "title": f"Evaluation of mode {mode}{' (deployed)' if a.mode in (None, 'deployed') and dep else ''} on {name}",
        "mode": mode,
        "mode_params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()},
        "rate_hz": rate,
        "speed_threshold": lib.speed_threshold,
    }
    classes = [(b, o) for b in lib.behaviours_ for o in ts.objects]
    report["reaching"] = rp.reaching_section(records, classes, Path(a.out), threshold=threshold)
    report["seconds"] = time.perf_counter() - t0
    _, md = rp.write_report(report, a.out)
    s = report["reaching"]["summary"]
    print(
        f"{name}: {len(trials)} trials at {rate:g} Hz, mode {mode}, threshold {threshold:g}: accuracy "
        f"{100 * s['accuracy']:.1f} %, earliness (correct) {100 * s['earliness_correct']:.1f} %, HM {s['hm']:.3f}, "
        f"forced at 100 %: {100 * report['reaching']['forced_accuracy'][1.0]:.1f} % -> {md}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(common.run_cli(main))
