"""Train a deployed recognizer from labelled demonstrations: one model folder holding the behaviour library, the
variant the configuration runs on (trajectory or multi-step fine-tuned), the model files it uses and the operating
point (parameters, threshold) chosen on the library's validation split, named in ``deployment.json``; prints a
report.

Examples::

    python -m dmp_recognition.cli.train --data build/data/reaching --out build/models/reaching
    python -m dmp_recognition.cli.train --generate --out build/models/reaching   # generated reaching set
    python -m dmp_recognition.cli.train --lasa --out build/models/lasa
    python -m dmp_recognition.cli.train --generate --library-only --out build/models/reaching_paper  # library only

What the folder holds and how each part is chosen: :mod:`dmp_recognition.recognition.deployment` (docs/deploy.md).
``--library-only`` writes the behaviour library alone (metadata.json + weights.pt; the paper's training unless
``--rollout-epochs`` is given). An existing model folder is never replaced without ``--force``, which keeps a copy
as ``NAME.bak-<UTC time>``; the new model is written atomically (a crash leaves the old one in place).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from dmp_recognition.cli import common
from dmp_recognition.cli.common import run_cli
from dmp_recognition.datasets.trials import backup_name
from dmp_recognition.dmp.library import BehaviourLibrary, demonstrations_from_trials
from dmp_recognition.recognition.deployment import DEFAULT_FINETUNE_EPOCHS, DEFAULT_MULTISTEP_EPOCHS


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the training CLI."""
    p = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="trial folder (manifest.json); its 'train' split is used")
    src.add_argument("--generate", action="store_true", help="use the generated reaching set (seed --seed)")
    src.add_argument("--lasa", action="store_true", help="use LASA handwriting (4 demos per shape)")
    p.add_argument("--out", required=True, help="model folder to write")
    p.add_argument("--split", default="train", help="split of --data to train on (default: train; 'all' = all)")
    p.add_argument("--seed", type=int, default=2010, help="data seed for --generate (default: 2010)")
    p.add_argument("--train-seed", type=int, default=0, help="network initialisation / validation split seed")
    p.add_argument(
        "--init-seed",
        type=int,
        default=None,
        help="network initialisation seed alone (default: --train-seed); the validation split stays --train-seed's",
    )
    p.add_argument(
        "--ensemble",
        type=int,
        default=1,
        metavar="K",
        help="average the forcing terms of K networks per behaviour, trained from K initialisations on the same "
        "validation split (default 1; K x the training time and a K x wider network per frame)",
    )
    p.add_argument("--hidden", type=int, nargs="+", default=[32, 32], help="hidden layer widths (default: 32 32)")
    p.add_argument("--max-epochs", type=int, default=3000, help="regression epochs (default: 3000)")
    p.add_argument(
        "--rollout-epochs",
        type=int,
        default=None,
        help="trajectory fine-tuning epochs of the fine-tuned library (default: "
        f"{DEFAULT_FINETUNE_EPOCHS}; 0 = no fine-tuned library); with --library-only, epochs after "
        "the regression (default: 0 = the paper's training)",
    )
    p.add_argument(
        "--multistep-epochs",
        type=int,
        default=None,
        help="epochs of multi-step fine-tuning (dmp_recognition.dmp.multistep: horizon 3, midpoint) of the "
        f"deployed folder's third library (default {DEFAULT_MULTISTEP_EPOCHS}; 0 = none); with --library-only, "
        "after the other training (default 0 = none)",
    )
    p.add_argument(
        "--library-only",
        action="store_true",
        help="write the behaviour library alone (no fine-tuned variant, no operating point)",
    )
    p.add_argument(
        "--candidates",
        choices=("default", "all"),
        default="default",
        help="default: deploy mode fused on the fine-tuned or the multi-step library (the one with the higher "
        "validation HM, clean and stressed), its prefix weight and threshold chosen on the validation split; all: "
        "choose among every candidate mode and library on the validation split (noisier on a few dozen validation "
        "trials; the report lists every candidate)",
    )
    p.add_argument(
        "--speed-threshold",
        type=float,
        default=None,
        help="trimming threshold, m/s (default: 0.05; LASA default: 5%% of each demo's peak)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--force", action="store_true", help="replace an existing --out model (a copy is kept as NAME.bak-<UTC time>)"
    )
    return p


def check_out(out: str | Path, force: bool) -> None:
    """Refuse an existing, non-empty ``out`` unless ``force`` (checked before training starts)."""
    out = Path(out)
    if out.exists() and not (out.is_dir() and not any(out.iterdir())) and not force:
        raise FileExistsError(
            f"--out {out} already exists; nothing was trained. Choose another --out, or add "
            f"--force to replace it (the old model is kept as {out.name}.bak-<UTC time>)"
        )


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


def load_training_data(a) -> tuple[list, str, str, float]:
    """(training trials, data set name from its manifest, source, rate in Hz) selected by the CLI arguments."""
    from dmp_recognition.preprocessing import stream_rate

    if a.data:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
        trials = ts.trials if a.split == "all" else ts.split(a.split)
        name, source = ts.description or Path(a.data).name, str(Path(a.data).resolve())
    elif a.generate:
        from dmp_recognition.datasets.reaching import generate_reaching

        ts = generate_reaching(seed=a.seed)
        trials, name, source = ts.train, f"generated reaching set, seed {a.seed}", f"--generate --seed {a.seed}"
    else:
        from dmp_recognition.datasets.lasa import load_lasa

        ts = load_lasa()
        trials, name, source = ts.train, "LASA handwriting", "--lasa"
    if not trials:
        raise FileNotFoundError(f"no training trials selected (split {a.split!r})")
    return trials, name, source, stream_rate(trials, declared=ts.rate_hz)


def load_training_trials(a) -> list:
    """Training trials selected by the CLI arguments."""
    return load_training_data(a)[0]


def speed_threshold(a) -> float | None:
    """Trimming threshold (m/s) of the arguments (None: the library's default)."""
    if a.speed_threshold is not None:
        return a.speed_threshold
    if a.lasa:
        from dmp_recognition.datasets.lasa import LASA_SPEED_THRESHOLD

        return LASA_SPEED_THRESHOLD
    return None


def deploy(a, trials: list, name: str, source: str, rate: float) -> int:
    """The deployed folder (the default) from the selected trials, data set name, source and rate (Hz)."""
    from dmp_recognition.recognition.deployment import DeploySettings, train_deployment

    settings = DeploySettings(
        hidden=tuple(a.hidden),
        max_epochs=a.max_epochs,
        seed=a.train_seed,
        init_seed=a.init_seed,
        ensemble=a.ensemble,
        finetune_epochs=DEFAULT_FINETUNE_EPOCHS if a.rollout_epochs is None else a.rollout_epochs,
        multistep_epochs=DEFAULT_MULTISTEP_EPOCHS if a.multistep_epochs is None else a.multistep_epochs,
        speed_threshold=speed_threshold(a),
        progress=not a.quiet,
        selection=a.candidates,
    )

    def before_write() -> None:
        check_out(a.out, a.force)  # nothing appeared there while training
        backup = keep_backup(a.out)
        if backup is not None:
            print(f"kept the previous {a.out} as {backup}")

    train_deployment(trials, a.out, settings, data_name=name, source=source, rate_hz=rate, before_write=before_write)
    return 0


def main(argv: list | None = None) -> int:
    """Entry point."""
    a = build_parser().parse_args(argv)
    check_out(a.out, a.force)
    if a.rollout_epochs is not None and a.rollout_epochs < 0:
        raise common.OptionError(f"--rollout-epochs must be >= 0, got {a.rollout_epochs}")
    if a.multistep_epochs is not None and a.multistep_epochs < 0:
        raise common.OptionError(f"--multistep-epochs must be >= 0, got {a.multistep_epochs}")
    for opt, seed in (("--train-seed", a.train_seed), ("--init-seed", a.init_seed)):
        if seed is not None and seed < 0:
            raise common.OptionError(f"{opt} must be >= 0, got {seed}")
    if a.ensemble < 1:
        raise common.OptionError(f"--ensemble must be >= 1, got {a.ensemble}")
    if a.ensemble > 1 and a.library_only:
        raise common.OptionError("--ensemble applies to the deployed folder, not to --library-only")
    trials, name, source, rate = load_training_data(a)
    if not a.library_only:
        from dmp_recognition.recognition.deployment import MIN_DEMONSTRATIONS, can_hold_out

        if can_hold_out(trials):
            return deploy(a, trials, name, source, rate)
        print(
            f"too few demonstrations to hold out a validation split (a behaviour needs {MIN_DEMONSTRATIONS}): "
            "training the behaviour library alone (no deployed configuration; the node runs it in paper mode)"
            + ("; --ensemble needs the validation split and is not applied" if a.ensemble > 1 else "")
        )
    st = speed_threshold(a)
    kw: dict[str, Any] = {} if st is None else {"speed_threshold": st}
    lib = BehaviourLibrary(
        hidden=tuple(a.hidden),
        max_epochs=a.max_epochs,
        rollout_epochs=a.rollout_epochs or 0,
        seed=a.train_seed,
        init_seed=a.init_seed,
        progress=not a.quiet,
        **kw,
    )
    t0 = time.perf_counter()
    lib.fit(demonstrations_from_trials(trials))
    if a.multistep_epochs:
        from dmp_recognition.dmp.multistep import multistep_finetuned

        lib = multistep_finetuned(lib, demonstrations_from_trials(trials), epochs=a.multistep_epochs)
    check_out(a.out, a.force)  # nothing appeared there while training
    backup = keep_backup(a.out)
    if backup is not None:
        print(f"kept the previous {a.out} as {backup}")
    folder = lib.save(a.out)
    summary = {
        b: {k: r[k] for k in ("demonstrations", "epochs", "val_mse_normalised") if k in r}
        for b, r in lib.training_report_["behaviours"].items()
    }
    print(
        f"trained {len(lib.behaviours_)} behaviours on {len(trials)} demonstrations in "
        f"{time.perf_counter() - t0:.1f} s -> {folder}"
    )
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
