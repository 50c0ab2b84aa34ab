"""Initialisation spread and ensembles of the deployed default: the same folder trained from other network
initialisations (same validation split), and the ensemble of those initialisations, on both reaching generators
(two seeds each) and LASA, against 1-NN DTW and k-NN.

For each data set and each initialisation seed S it trains the whole model folder (``python -m
dmp_recognition.cli.train --data SET --out build/models/ensemble/<set>_init<S> --init-seed S``; LASA:
``--lasa``). The ensemble averages the members' forcing terms: the deployed library of every member folded into
one library of K x wider networks (:func:`dmp_recognition.dmp.ensemble.ensemble_library`); its configuration is
chosen on the same validation split by
:func:`dmp_recognition.recognition.deployment.deploy_libraries` (``<set>_ens<K>``). Each folder is measured as
deployed (``python -m dmp_recognition.cli.compare --data SET --model MODEL --mode deployed``) and the script prints
one row per (set, model): training wall time, the library the validation split chose, test HM and accuracy forced at
100 % of the motion for the deployed mode, 1-NN DTW and k-NN, and whether the target holds (HM above both
baselines, forced accuracy at most 2 points below DTW's); then per set the members' mean and range.

    python bench/ensemble_study.py --no-lasa                 # initialisations 0 (the default), 101, 202
    python bench/ensemble_study.py --sets reaching_alt_2010 --seeds 0 1 2 3 4

Initialisation 0 is the default ``train`` folder (``--init-seed`` unset gives the same networks). Existing folders
are reused (``--retrain`` replaces them). ``train --ensemble K`` builds the same kind of ensemble in one command
(members from the initialisations 0 .. K-1). The ensemble's per-frame cost is that of a network of K x the width
(``python bench/bench_modes_update.py --model build/models/ensemble/<set>_ens3/multistep``).
"""

import argparse
import json
from pathlib import Path

from network_width_study import (  # noqa: E402  (bench/ is the script's folder)
    add_study_arguments,
    compare_row,
    ensure_data,
    run,
)


def _args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 101, 202], help="initialisation seeds (members)")
    add_study_arguments(p, "ensemble", "leave LASA out (each member trains for ~15 min)")
    return p.parse_args()


def build_ensemble(name: str, data: Path, members: list[Path], out: Path) -> None:
    """The ensemble of the members' deployed libraries, deployed on their validation split into ``out``."""
    from dmp_recognition.datasets.trials import read_trials
    from dmp_recognition.dmp.ensemble import ensemble_library
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.recognition.deployment import LIBRARY_FOLDERS, Deployment, deploy_libraries

    deps = [Deployment.load(m) for m in members]
    roles = {d.spec.deployed.library for d in deps}
    role = deps[0].spec.deployed.library
    if len(roles) > 1:
        print(f"{name}: the members chose different libraries {sorted(roles)}; folding each one's choice", flush=True)
    libs = [BehaviourLibrary.load(m / LIBRARY_FOLDERS[d.spec.deployed.library]) for m, d in zip(members, deps)]
    reg = BehaviourLibrary.load(members[0] / LIBRARY_FOLDERS["regression"])
    ts = read_trials(data)
    deploy_libraries(
        {"regression": reg, role: ensemble_library(libs)},
        ts.split("train"),
        out,
        data_name=f"{ts.description or name}, ensemble of {len(libs)}",
        source=str(data),
        rate_hz=ts.rate_hz,
        log=lambda line: None,
    )


def measure(name: str, model: Path, data: Path, args, train_s) -> dict:
    """The deployed configuration of ``model`` on the test split of ``data``: the row of figures."""
    row = {"set": name, "model": model.name, "train_s": train_s}
    row.update(compare_row(data, model, args.models / "compare" / model.name))
    return row


def print_row(r: dict) -> None:
    t = f"{r['train_s']:9.0f}" if r["train_s"] is not None else ("  (built)" if "_ens" in r["model"] else "   (kept)")
    dep, dtw = r["deployed"], r["dtw"]
    print(
        f"{r['set']:19s} {r['model']:26s} {t} {r['library']:10s} {dep[0]:11.3f} / {100 * dep[1]:5.1f} %"
        f" {dtw[0]:7.3f} / {100 * dtw[1]:5.1f} % {r['knn'][0]:8.3f}  {'yes' if r['met'] else 'no'}",
        flush=True,
    )


def main() -> None:
    args = _args()
    sets = [s for s in args.sets if not (args.no_lasa and s == "lasa")]
    print(
        "set                 model                      train s  library    deployed HM / forced  DTW HM / forced  "
        "k-NN HM  met"
    )
    rows = []
    for name in sets:
        data = ensure_data(name, args.data)
        members, set_rows = [], []
        for seed in args.seeds:
            model = args.models / f"{name}_init{seed}"
            train_s = None
            if args.retrain or not (model / "deployment.json").exists():
                source = ["--lasa"] if name == "lasa" else ["--data", str(data)]
                train_s = run(
                    ["dmp_recognition.cli.train", *source, "--out", str(model), "--init-seed", str(seed), "--quiet"]
                    + (["--force"] if model.exists() else [])
                )
            members.append(model)
            set_rows.append(measure(name, model, data, args, train_s))
            print_row(set_rows[-1])
        ens = args.models / f"{name}_ens{len(members)}"
        if args.retrain or not (ens / "deployment.json").exists():
            build_ensemble(name, data, members, ens)
        set_rows.append(measure(name, ens, data, args, None))
        print_row(set_rows[-1])
        hm = [r["deployed"][0] for r in set_rows[:-1]]
        forced = [100 * r["deployed"][1] for r in set_rows[:-1]]
        print(
            f"{name:19s} members: HM mean {sum(hm) / len(hm):.3f} (range {min(hm):.3f}-{max(hm):.3f}), forced mean "
            f"{sum(forced) / len(forced):.1f} % ({min(forced):.1f}-{max(forced):.1f} %); ensemble "
            f"{set_rows[-1]['deployed'][0]:.3f} / {100 * set_rows[-1]['deployed'][1]:.1f} %",
            flush=True,
        )
        rows += set_rows
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
