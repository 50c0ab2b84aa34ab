"""Compare recognizer modes and baselines on the reaching set, its stress variants and LASA, or on your own trial
folder with your own model; write the report (markdown + JSON + figures + calibration files).

Examples::

    python -m dmp_recognition.cli.compare                    # regenerates docs/comparison/
    python -m dmp_recognition.cli.compare --out /tmp/cmp --no-lasa
    python -m dmp_recognition.cli.compare --data my_trials --model my_model --mode recommended --out /tmp/mine
    python -m dmp_recognition.cli.compare --data my_trials --model my_model --mode reanchored \\
        --mode-params '{horizon: 5}' --mode paper --out /tmp/mine

Without ``--data``: models are the reproduction's (build/models/reaching_paper, build/models/lasa_paper; trained if
missing) and, for the modes, trajectory fine-tuned libraries (``BehaviourLibrary(rollout_epochs=200)``,
build/models/reaching_rollout200, build/models/lasa_rollout200; trained if missing: ~35 s for reaching, ~13 min for
LASA on 2 busy cores); the method names of the modes on the fine-tuned library end in " +ft". Paper mode always
runs on the reproduction's library. With ``--data DIR --model MODEL``: each ``--mode`` (default: the recommended
configuration; repeat it to compare several, ``--mode-params`` and ``--threshold`` apply to all) against 1-NN DTW,
the k-NN and the Gaussian prefix baselines, operating points chosen on the model's stored validation split, the
test split reported; the data set is named from its manifest and runs at its rate. The protocol is in
:mod:`dmp_recognition.evaluation.comparison`, the experiments in :mod:`dmp_recognition.evaluation.experiments`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from dmp_recognition.cli import common

FINETUNE_EPOCHS = 200  # trajectory fine-tuning of the second library (BehaviourLibrary(rollout_epochs=...))
STRESS_DRAWS = 5  # draws of each random stress variant (speed, noise, dropout)


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the comparison CLI."""
    from dmp_recognition.recognition.modes import mode_names

    p = argparse.ArgumentParser(
        prog="compare", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--out", default="docs/comparison", help="report folder (default: docs/comparison)")
    p.add_argument("--models", default="build/models", help="model cache folder (default: build/models)")
    p.add_argument("--no-lasa", action="store_true", help="skip LASA")
    p.add_argument("--no-stress", action="store_true", help="skip the stress variants")
    p.add_argument(
        "--no-finetuned",
        action="store_true",
        help="run the modes on the reproduction's library only (no trajectory fine-tuned library)",
    )
    p.add_argument(
        "--stress-draws",
        type=int,
        default=STRESS_DRAWS,
        help=f"independent draws of each random stress variant (default: {STRESS_DRAWS})",
    )
    p.add_argument("--seed", type=int, default=2010, help="data seed (default: 2010)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    own = p.add_argument_group("your own data (instead of the reaching set and LASA)")
    own.add_argument("--data", help="trial folder (manifest.json) with train and test splits")
    own.add_argument("--model", help="model folder trained on the train split of --data")
    own.add_argument(
        "--mode",
        action="append",
        choices=[*mode_names(), "recommended", "deployed"],
        help="mode to measure (repeatable; default: deployed for a deployed model folder, else "
        "recommended); deployed = the folder's configuration at its threshold, paper = paper mode "
        "on its regression-trained library",
    )
    own.add_argument("--mode-params", default="", help="parameters of the modes as a YAML mapping")
    own.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="fixed decision threshold (default: chosen on the validation split)",
    )
    return p


def own_data(a) -> dict:
    """``--data DIR --model MODEL``: the chosen modes against the baselines; returns the report."""
    from dmp_recognition.cli.evaluate import data_of_deployment, model_configuration
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.evaluation.experiments import own_data_comparison
    from dmp_recognition.recognition import deployment as dp

    if not a.model:
        raise common.OptionError("--data needs --model (a model trained on the train split of --data)")
    deployed = dp.is_deployment(a.model)
    lib = dp.Deployment.load(a.model).libraries["regression"] if deployed else BehaviourLibrary.load(a.model)
    where = argparse.Namespace(data=a.data, generate=False, lasa=False, split="test", seed=a.seed)
    if deployed and not a.data:
        data_of_deployment(where, dp.Deployment.load(a.model))
    ts, test, name = common.data_from_arguments(where)
    train = ts.split("train")
    rate = common.check_model_for_data(lib, ts, train + test)
    modes = {}
    for mode in a.mode or ([dp.DEPLOYED] if deployed else ["recommended"]):
        mlib, resolved, params, dep = model_configuration(a.model, mode, a.mode_params, a.threshold)
        if a.threshold is None and mode != dp.DEPLOYED and (dep is None or dep.which(mode) != "reject"):
            params.pop("threshold", None)  # chosen on the validation split (a folder's configuration: its own)
        modes[mode if mode == resolved else f"{mode} ({resolved})"] = (resolved, params, mlib)
    sec = own_data_comparison(lib, train, test, modes, rate, Path(a.out), name, progress=not a.quiet)
    return {"own": sec}


def _deployed(model) -> bool:
    from dmp_recognition.recognition.deployment import is_deployment

    return is_deployment(model)


def generated_and_lasa(a) -> dict:
    """The reaching set (with stress variants and leave-one-out) and LASA; returns the report's data sets."""
    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.evaluation import reproduction as rp
    from dmp_recognition.evaluation.experiments import DatasetComparison, save_model_files

    out, models, datasets = Path(a.out), Path(a.models), {}
    ts = generate_reaching(seed=a.seed)
    libs = {"": rp.load_or_train(models / "reaching_paper", ts.train, progress=not a.quiet, require_split=True)[0]}
    if not a.no_finetuned:
        libs[" +ft"] = rp.load_or_train(
            models / f"reaching_rollout{FINETUNE_EPOCHS}",
            ts.train,
            progress=not a.quiet,
            require_split=True,
            rollout_epochs=FINETUNE_EPOCHS,
        )[0]
    stress = None
    if not a.no_stress:
        from dmp_recognition.evaluation.stress import stress_draws

        stress = stress_draws(ts.test, draws=a.stress_draws)  # transformations of the same test trials (same ids)
    sec = DatasetComparison("reaching", libs, ts.train, ts.test, out, ts.rate_hz).run(stress, leave_out=True)
    save_model_files(sec, out, "reaching")
    datasets["reaching"] = sec
    print(f"reaching done ({sec['seconds']:.0f} s); best mode {sec['best_mode']}")
    if not a.no_lasa:
        from dmp_recognition.datasets.lasa import load_lasa

        la = load_lasa()
        llibs = {"": rp.load_or_train(models / "lasa_paper", la.train, progress=not a.quiet, require_split=True)[0]}
        if not a.no_finetuned:
            llibs[" +ft"] = rp.load_or_train(
                models / f"lasa_rollout{FINETUNE_EPOCHS}",
                la.train,
                progress=not a.quiet,
                require_split=True,
                rollout_epochs=FINETUNE_EPOCHS,
            )[0]
        lsec = DatasetComparison("lasa", llibs, la.train, la.test, out, la.rate_hz).run(None, leave_out=False)
        save_model_files(lsec, out, "lasa")
        datasets["lasa"] = lsec
        print(f"LASA done ({lsec['seconds']:.0f} s); best mode {lsec['best_mode']}")
    return {"datasets": datasets}


def print_summary(report: dict) -> None:
    """One line per headline method of every data set."""
    rows = [
        (name, m, sec["methods"][m]["test"])
        for name, sec in report.get("datasets", {}).items()
        for m in ("paper (Upsilon 1.9)", "paper", sec["best_mode"], "Gaussian prefix")
    ]
    if "own" in report:
        rows += [(report["own"]["name"], m, r["test"]) for m, r in report["own"]["methods"].items()]
    for name, m, t in rows:
        print(
            f"{name[:30]:30s} {m:32s} A {100 * t['accuracy']:5.1f} %  E(all) {100 * t['earliness_all']:5.1f} %  "
            f"HM {t['hm']:.3f}"
        )


def main(argv: list | None = None) -> int:
    """Entry point."""
    from dmp_recognition.evaluation import reproduction as rp
    from dmp_recognition.evaluation.comparison_report import markdown

    a = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {
        "command": "python -m dmp_recognition.cli.compare" + (" " + " ".join(argv) if argv else ""),
        "date": rp.now(),
    }
    report.update(own_data(a) if a.data or (a.model and _deployed(a.model)) else generated_and_lasa(a))
    report["seconds"] = time.perf_counter() - t0
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float), encoding="utf-8")
    (out / "report.md").write_text(markdown(report), encoding="utf-8")
    print_summary(report)
    print(f"report: {out / 'report.md'} ({report['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(common.run_cli(main))
