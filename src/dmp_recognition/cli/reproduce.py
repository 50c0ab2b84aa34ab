"""Reproduce the paper end to end: generate the reaching set, train (if no model yet), recognize the test
trials, and write figures 5-7, table 1, A/E/HM and the LASA evaluation to docs/reproduction/.

Example::

    python -m dmp_recognition.cli.reproduce                  # what `make reproduce` runs
    python -m dmp_recognition.cli.reproduce --retrain --no-lasa
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from dmp_recognition.cli.common import run_cli
from dmp_recognition.evaluation import reproduction as rp


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the reproduction CLI."""
    p = argparse.ArgumentParser(prog="reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="docs/reproduction", help="report folder (default: docs/reproduction)")
    p.add_argument("--models", default="build/models", help="model cache folder (default: build/models)")
    p.add_argument("--retrain", action="store_true", help="train even if a model exists")
    p.add_argument("--no-lasa", action="store_true", help="skip the LASA evaluation")
    p.add_argument("--threshold", type=float, default=rp.PAPER_THRESHOLD, help="Upsilon (default: 1.9)")
    p.add_argument("--seed", type=int, default=2010, help="data seed (default: 2010)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def main(argv: list | None = None) -> int:
    """Entry point."""
    from dmp_recognition.datasets.reaching import generate_reaching

    a = build_parser().parse_args(argv)
    t_start = time.perf_counter()
    out, models = Path(a.out), Path(a.models)
    ts = generate_reaching(seed=a.seed)
    lib, trained = rp.load_or_train(models / "reaching_paper", ts.train, a.retrain, progress=not a.quiet)
    print(
        f"reaching: {len(ts.train)} training / {len(ts.test)} test trials; model "
        f"{'trained' if trained else 'loaded'} ({models / 'reaching_paper'})"
    )
    records = rp.evaluate_trials(lib, ts.test, progress=not a.quiet)
    report: dict[str, Any] = {
        "command": "python -m dmp_recognition.cli.reproduce" + (" " + " ".join(argv) if argv else ""),
        "date": rp.now(),
        "data": f"generated reaching set, seed {a.seed}, 300 trials, 60/40 split",
        "model": "paper training (eq. 5 regression), K = 10, D = 2 sqrt(10)",
    }
    report["reaching"] = rp.reaching_section(records, ts.classes, out, threshold=a.threshold)
    report["reaching"]["streaming"] = rp.evaluate_streaming(lib, ts.test, threshold=a.threshold)
    if not a.no_lasa:
        from dmp_recognition.datasets.lasa import load_lasa

        la = load_lasa()
        llib, ltrained = rp.load_or_train(models / "lasa_paper", la.train, a.retrain, progress=not a.quiet)
        state = "trained" if ltrained else "loaded"
        print(f"LASA: {len(la.train)} training / {len(la.test)} test demos; model {state}")
        lrec = rp.evaluate_trials(llib, la.test, progress=not a.quiet)
        report["lasa"] = rp.lasa_section(lrec, out, threshold=a.threshold)
    report["seconds"] = time.perf_counter() - t_start
    js, md = rp.write_report(report, out)
    s = report["reaching"]["summary"]
    print(
        f"\nPaper mode, Upsilon = {a.threshold}: accuracy {100 * s['accuracy']:.1f} % (paper: 90 %), decision at "
        f"{100 * s['earliness_correct']:.1f} % of the motion for correct decisions (paper: 33 %), "
        f"HM {s['hm']:.3f}, {s['decided']}/{s['trials']} decided"
    )
    st = report["reaching"]["streaming"]
    print(
        f"Paper mode with the node's causal onset detection: accuracy {100 * st['accuracy']:.1f} %, decision at "
        f"{100 * st['earliness_correct']:.1f} % of the motion (correct), HM {st['hm']:.3f}"
    )
    if "lasa" in report:
        ls = report["lasa"]["summary"]
        fa = report["lasa"]["forced_accuracy"]
        print(
            f"LASA, Upsilon = {a.threshold}: accuracy {100 * ls['accuracy']:.1f} %, decision at "
            f"{100 * ls['earliness_all']:.1f} % of the motion; forced at 30 %: {100 * fa[0.3]:.1f} %"
        )
    print(f"report: {md} ({report['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
