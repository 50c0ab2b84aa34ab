"""Generate the reaching data set (paper section 4) into a trial folder.

Example::

    python -m dmp_recognition.cli.generate --out build/data/reaching
    python -m dmp_recognition.cli.generate --out /tmp/fast --speed-scale 0.7 1.4   # stress variant
    python -m dmp_recognition.cli.generate --generator reaching_alt --out build/data/reaching_alt  # second generator

An existing trial folder (one with a manifest, or anything in it) is never overwritten: ``--force`` moves it aside
to ``NAME.bak-<UTC time>`` first, so recorded trials are never lost.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.reaching_alt import GENERATORS, generate
from dmp_recognition.datasets.trials import backup_name, write_trials


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the generator CLI."""
    p = argparse.ArgumentParser(prog="generate", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output trial folder (manifest.json + trials/*.csv)")
    p.add_argument("--seed", type=int, default=2010, help="seed of the whole set (default: 2010)")
    p.add_argument("--repetitions", type=int, default=50, help="trials per class (default: 50)")
    p.add_argument(
        "--generator",
        choices=sorted(GENERATORS),
        default="reaching",
        help="reaching: the paper-like generator; reaching_alt: the second, independently designed one "
        "(other paths, tempo and start spread; every behaviour ends at the object); default reaching",
    )
    p.add_argument(
        "--speed-scale",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="stress: scale each trial's speed by a factor in [LO, HI]",
    )
    p.add_argument("--noise-scale", type=float, default=1.0, help="stress: multiply the marker noise")
    p.add_argument("--dropout-max", type=int, default=None, help="stress: longest occlusion burst, frames")
    p.add_argument("--dropout-prob", type=float, default=None, help="stress: per-frame burst start probability")
    p.add_argument(
        "--force", action="store_true", help="replace an existing --out folder (it is kept as NAME.bak-<UTC time>)"
    )
    return p


def make_room(out: str | Path, force: bool, what: str = "trial folder", dry_run: bool = False) -> Path | None:
    """Check that ``out`` may be written: a missing or empty folder is fine; an existing one needs ``force`` and
    is then moved aside to ``NAME.bak-<UTC time>`` (returned; ``dry_run``: only checked). Raises FileExistsError
    without ``force``."""
    out = Path(out)
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return None
    if not force:
        raise FileExistsError(
            f"--out {out} already exists (a {what}); nothing was written. Choose another --out, "
            f"or add --force to replace it (the old one is kept as {out.name}.bak-<UTC time>)"
        )
    if dry_run:
        return None
    backup = backup_name(out)
    shutil.move(str(out), str(backup))
    return backup


def main(argv: list | None = None) -> int:
    """Entry point."""
    p = build_parser()
    a = p.parse_args(argv)
    stress = a.speed_scale or a.noise_scale != 1.0 or a.dropout_max is not None or a.dropout_prob is not None
    if a.generator != "reaching":
        if stress:
            p.error("the stress options (--speed-scale, --noise-scale, --dropout-*) apply to --generator reaching")
        make_room(a.out, force=a.force, dry_run=True)
        return _write(a, generate(a.generator, seed=a.seed, repetitions=a.repetitions))
    params = ReachingParameters(
        repetitions=a.repetitions,
        noise_scale=a.noise_scale,
        speed_scale=tuple(a.speed_scale) if a.speed_scale else None,
    )
    if a.dropout_max is not None:
        params.dropout_max = a.dropout_max
    if a.dropout_prob is not None:
        params.dropout_prob = a.dropout_prob
    make_room(a.out, force=a.force, dry_run=True)  # refuse before any work
    return _write(a, generate_reaching(params, seed=a.seed))


def _write(a: argparse.Namespace, ts) -> int:
    backup = make_room(a.out, a.force)
    if backup is not None:
        print(f"kept the previous {a.out} as {backup}")
    path = write_trials(a.out, ts)
    print(f"wrote {len(ts.trials)} trials ({len(ts.train)} train, {len(ts.test)} test) to {path.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
