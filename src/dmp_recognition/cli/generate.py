"""Generate the reaching data set (paper section 4) into a trial folder.

Example::

    python -m dmp_recognition.cli.generate --out build/data/reaching
    python -m dmp_recognition.cli.generate --out /tmp/fast --speed-scale 0.7 1.4   # stress variant
"""

from __future__ import annotations

import argparse
import sys

from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.trials import write_trials


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the generator CLI."""
    p = argparse.ArgumentParser(prog="generate", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output trial folder (manifest.json + trials/*.csv)")
    p.add_argument("--seed", type=int, default=2010, help="seed of the whole set (default: 2010)")
    p.add_argument("--repetitions", type=int, default=50, help="trials per class (default: 50)")
    p.add_argument("--speed-scale", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="stress: scale each trial's speed by a factor in [LO, HI]")
    p.add_argument("--noise-scale", type=float, default=1.0, help="stress: multiply the marker noise")
    p.add_argument("--dropout-max", type=int, default=None, help="stress: longest occlusion burst, frames")
    p.add_argument("--dropout-prob", type=float, default=None, help="stress: per-frame burst start probability")
    return p


def main(argv: list | None = None) -> int:
    """Entry point."""
    a = build_parser().parse_args(argv)
    params = ReachingParameters(repetitions=a.repetitions, noise_scale=a.noise_scale,
                                speed_scale=tuple(a.speed_scale) if a.speed_scale else None)
    if a.dropout_max is not None:
        params.dropout_max = a.dropout_max
    if a.dropout_prob is not None:
        params.dropout_prob = a.dropout_prob
    ts = generate_reaching(params, seed=a.seed)
    path = write_trials(a.out, ts)
    print(f"wrote {len(ts.trials)} trials ({len(ts.train)} train, {len(ts.test)} test) to {path.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
