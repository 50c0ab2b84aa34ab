"""Train a behaviour library (one forcing network per behaviour) from labelled demonstrations.

Examples::

    python -m dmp_recognition.cli.train --data build/data/reaching --out build/models/reaching
    python -m dmp_recognition.cli.train --generate --out build/models/reaching   # generated reaching set
    python -m dmp_recognition.cli.train --lasa --out build/models/lasa

An existing model folder is never replaced without ``--force``, which keeps a copy as ``NAME.bak-<UTC time>``;
the new model is written atomically (a crash leaves the old one in place).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.trials import backup_name
from dmp_recognition.dmp.library import BehaviourLibrary, demonstrations_from_trials


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the training CLI."""
    p = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="trial folder (manifest.json); its 'train' split is used")
    src.add_argument("--generate", action="store_true", help="use the generated reaching set (seed --seed)")
    src.add_argument("--lasa", action="store_true", help="use LASA handwriting (4 demos per shape)")
    p.add_argument("--out", required=True, help="model folder to write (metadata.json + weights.pt)")
    p.add_argument("--split", default="train", help="split of --data to train on (default: train; 'all' = all)")
    p.add_argument("--seed", type=int, default=2010, help="data seed for --generate (default: 2010)")
    p.add_argument("--train-seed", type=int, default=0, help="network initialisation / validation split seed")
    p.add_argument("--hidden", type=int, nargs="+", default=[32, 32], help="hidden layer widths (default: 32 32)")
    p.add_argument("--max-epochs", type=int, default=3000, help="regression epochs (default: 3000)")
    p.add_argument("--rollout-epochs", type=int, default=0,
                   help="trajectory fine-tuning epochs after regression (default: 0 = the paper's training)")
    p.add_argument("--speed-threshold", type=float, default=None,
                   help="trimming threshold, m/s (default: 0.05; LASA default: 5%% of each demo's peak)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out model (a copy is kept as NAME.bak-<UTC time>)")
    return p


def check_out(out: str | Path, force: bool) -> None:
    """Refuse an existing, non-empty ``out`` unless ``force`` (checked before training starts)."""
    out = Path(out)
    if out.exists() and not (out.is_dir() and not any(out.iterdir())) and not force:
        raise FileExistsError(f"--out {out} already exists; nothing was trained. Choose another --out, or add "
                              f"--force to replace it (the old model is kept as {out.name}.bak-<UTC time>)")


def keep_backup(out: str | Path) -> Path | None:
    """Copy an existing, non-empty ``out`` to ``NAME.bak-<UTC time>`` (returned; None when there is nothing)."""
    out = Path(out)
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return None
    backup = backup_name(out)
    if out.is_dir():
        shutil.copytree(out, backup, symlinks=True)
    else:
        shutil.copy2(out, backup)
    return backup


def load_training_trials(a) -> list:
    """Training trials selected by the CLI arguments."""
    if a.data:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
        return ts.trials if a.split == "all" else ts.split(a.split)
    if a.generate:
        from dmp_recognition.datasets.reaching import generate_reaching

        return generate_reaching(seed=a.seed).train
    from dmp_recognition.datasets.lasa import load_lasa

    return load_lasa().train


def main(argv: list | None = None) -> int:
    """Entry point."""
    a = build_parser().parse_args(argv)
    check_out(a.out, a.force)
    trials = load_training_trials(a)
    if not trials:
        raise FileNotFoundError("no training trials selected")
    kw = {}
    if a.speed_threshold is not None:
        kw["speed_threshold"] = a.speed_threshold
    elif a.lasa:
        from dmp_recognition.datasets.lasa import LASA_SPEED_THRESHOLD

        kw["speed_threshold"] = LASA_SPEED_THRESHOLD
    lib = BehaviourLibrary(hidden=tuple(a.hidden), max_epochs=a.max_epochs, rollout_epochs=a.rollout_epochs,
                           seed=a.train_seed, progress=not a.quiet, **kw)
    t0 = time.perf_counter()
    lib.fit(demonstrations_from_trials(trials))
    check_out(a.out, a.force)  # nothing appeared there while training
    backup = keep_backup(a.out)
    if backup is not None:
        print(f"kept the previous {a.out} as {backup}")
    folder = lib.save(a.out)
    summary = {b: {k: r[k] for k in ("demonstrations", "epochs", "val_mse_normalised") if k in r}
               for b, r in lib.training_report_["behaviours"].items()}
    print(f"trained {len(lib.behaviours_)} behaviours on {len(trials)} demonstrations in "
          f"{time.perf_counter() - t0:.1f} s -> {folder}")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
