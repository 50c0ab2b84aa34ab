"""Evaluate a trained behaviour library on test trials: figures 5-7, table 1, A/E/HM, the Upsilon sweep and
accuracy forced at 10 %..100 % of the motion, written as report.md + report.json.

Examples::

    python -m dmp_recognition.cli.evaluate --model build/models/reaching_paper --generate --out /tmp/eval
    python -m dmp_recognition.cli.evaluate --model my_model --data my_trials --split test --out /tmp/eval
    python -m dmp_recognition.cli.evaluate --model build/models/lasa_paper --lasa --out /tmp/lasa
"""

from __future__ import annotations

import argparse
import sys
import time

from dmp_recognition.cli.common import run_cli
from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.evaluation import reproduction as rp


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the evaluation CLI."""
    p = argparse.ArgumentParser(prog="evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="model folder (metadata.json + weights.pt)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="trial folder (manifest.json)")
    src.add_argument("--generate", action="store_true", help="the generated reaching set (seed --seed)")
    src.add_argument("--lasa", action="store_true", help="LASA handwriting (test demos 4-6)")
    p.add_argument("--split", default="test", help="split of --data to evaluate (default: test)")
    p.add_argument("--seed", type=int, default=2010, help="data seed for --generate (default: 2010)")
    p.add_argument("--threshold", type=float, default=rp.PAPER_THRESHOLD, help="Upsilon (default: 1.9)")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list | None = None) -> int:
    """Entry point."""
    a = build_parser().parse_args(argv)
    lib = BehaviourLibrary.load(a.model)
    if a.data:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
        trials = ts.split(a.split)
    elif a.generate:
        from dmp_recognition.datasets.reaching import generate_reaching

        ts = generate_reaching(seed=a.seed)
        trials = ts.test
    else:
        from dmp_recognition.datasets.lasa import load_lasa

        ts = load_lasa()
        trials = ts.test
    if not trials:
        raise FileNotFoundError(f"no trials in split {a.split!r}")
    missing = {tr.behaviour for tr in trials} - set(lib.behaviours_)
    if missing:
        raise KeyError(f"the model does not know the behaviours {sorted(missing)} of the test trials")
    t0 = time.perf_counter()
    records = rp.evaluate_trials(lib, trials, progress=not a.quiet)
    report = {"command": "python -m dmp_recognition.cli.evaluate " + " ".join(argv or sys.argv[1:]),
              "date": rp.now(), "data": a.data or ("generated reaching set" if a.generate else "LASA"),
              "model": str(a.model)}
    classes = [(b, o) for b in lib.behaviours_ for o in ts.objects]
    report["reaching"] = rp.reaching_section(records, classes, __import__("pathlib").Path(a.out),
                                             threshold=a.threshold)
    report["seconds"] = time.perf_counter() - t0
    _, md = rp.write_report(report, a.out)
    s = report["reaching"]["summary"]
    print(f"{len(trials)} trials, Upsilon = {a.threshold}: accuracy {100 * s['accuracy']:.1f} %, "
          f"earliness (correct) {100 * s['earliness_correct']:.1f} %, HM {s['hm']:.3f} -> {md}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
