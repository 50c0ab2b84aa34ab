#!/usr/bin/env python3
"""Write the rest checks and the leave-one-out library that the rostests use, from the shipped fine-tuned model.

- ``test/data/rest_check_reaching.json``: every behaviour of ``test/data/model_reaching_ft``;
- ``test/data/model_reaching_ft_RD/`` (that library without behaviour L) and ``test/data/rest_check_reaching_RD.json``
  (its rest check): "L" is then an unknown action for ``test/rostest/recognizer_replay_unknown.test``.

With ``--deployed`` it writes instead the deployed recognizer the demo runs by default, ``models/reaching_deployed``
(``python -m dmp_recognition.cli.train --generate --seed 2010 --out models/reaching_deployed --force``: the
behaviour library, its fine-tuned variant if chosen, the model files and the operating point chosen on the
library's validation split; about 420 kB, most of it the fused mode's prefix templates).

Rest points come from the gradient-training demonstrations of the generated reaching set (seed 2010) and the
threshold from the library's held-out demonstrations (the protocol of ``python -m dmp_recognition.cli.compare``);
no test trial is used. Run from the repository root with the venv (``source tools/env.sh``)::

    python tools/make_test_models.py
    python tools/make_test_models.py --deployed
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LEFT_OUT = "L"
DEPLOYED = ROOT / "models" / "reaching_deployed"  # the demo's default model (cli/demo.py)


def main(argv: list | None = None) -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default=str(ROOT / "test/data/model_reaching_ft"), help="source library folder")
    p.add_argument("--out", default=str(ROOT / "test/data"), help="output folder (default: test/data)")
    p.add_argument(
        "--deployed",
        action="store_true",
        help=f"write the demo's deployed recognizer {DEPLOYED.relative_to(ROOT)} instead",
    )
    a = p.parse_args(argv)
    if a.deployed:
        from dmp_recognition.cli import train
        from dmp_recognition.cli.common import run_cli

        return run_cli(train.main, ["--generate", "--seed", "2010", "--out", str(DEPLOYED), "--force", "--quiet"])

    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.evaluation.comparison import library_subset, validation_split
    from dmp_recognition.recognition.rest_check import RestCheck

    lib = BehaviourLibrary.load(a.model)
    train = generate_reaching(seed=2010).train
    fit, val = validation_split(lib, train)
    out = Path(a.out)

    full = RestCheck.fit(fit, behaviours=lib.behaviours_)
    full.calibrate(val)
    print(
        f"rest check, all behaviours: threshold {100 * full.threshold:.1f} cm -> "
        f"{full.save(out / 'rest_check_reaching.json')}"
    )

    known = [b for b in lib.behaviours_ if b != LEFT_OUT]
    sub = library_subset(lib, known)
    sub.training_report_ = {
        **lib.training_report_,
        "behaviours": {b: r for b, r in lib.training_report_.get("behaviours", {}).items() if b in known},
        "subset_of": str(Path(a.model).name),
        "left_out": LEFT_OUT,
    }
    folder = sub.save(out / f"model_reaching_ft_{''.join(known)}")
    rc = RestCheck.fit([t for t in fit if t.behaviour != LEFT_OUT], behaviours=known)
    rc.calibrate([t for t in val if t.behaviour != LEFT_OUT])
    path = rc.save(out / f"rest_check_reaching_{''.join(known)}.json")
    print(f"library without {LEFT_OUT}: {folder}; its rest check: threshold {100 * rc.threshold:.1f} cm -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
