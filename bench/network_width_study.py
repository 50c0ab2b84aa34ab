"""Forcing-network width study: the deployed default trained with other hidden widths, on both reaching generators
(two seeds each) and LASA, against 1-NN DTW and k-NN, with the training time.

For each data set and each width W it trains the whole model folder (``python -m dmp_recognition.cli.train --data
SET --out build/models/width/<set>_h<W> --hidden W W``; LASA: ``--lasa``), then measures the deployed
configuration on the set's test split (``python -m dmp_recognition.cli.compare --data SET --model MODEL --mode
deployed``) and prints one row per (set, width): training wall time, the library the validation split chose,
test HM and accuracy forced at 100 % of the motion for the deployed mode, 1-NN DTW and k-NN, and whether the
target holds (HM above both baselines, forced accuracy at most 2 points below DTW's).

    python bench/network_width_study.py                        # widths 32 (the shipped default) and 16
    python bench/network_width_study.py --widths 16 24 --sets reaching_2010 reaching_alt_2011
    python bench/network_width_study.py --no-lasa              # LASA's training is the longest (~7-25 min)

Data sets are written to ``build/data/<set>`` when missing (``reaching_<seed>``: the first generator,
``reaching_alt_<seed>``: the second, ``lasa``: the LASA shapes, 4 demonstrations per shape to train, 3 to test).
Existing model folders are reused (``--retrain`` replaces them). The per-frame cost of a width is measured by
``python bench/bench_modes_update.py --model MODEL``.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETS = ("reaching_2010", "reaching_2011", "reaching_alt_2010", "reaching_alt_2011", "lasa")


def _args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--widths", type=int, nargs="+", default=[32, 16], help="hidden widths W (two layers of W)")
    add_study_arguments(p, "width", "leave LASA out")
    return p.parse_args()


def add_study_arguments(p: argparse.ArgumentParser, models: str, no_lasa_help: str) -> None:
    """The options every study here takes: data sets, LASA, retraining, data and model folders (the latter
    ``build/models/<models>``), the JSON output."""
    p.add_argument("--sets", nargs="+", default=list(SETS), choices=SETS, help="data sets (default: all five)")
    p.add_argument("--no-lasa", action="store_true", help=no_lasa_help)
    p.add_argument("--retrain", action="store_true", help="replace existing model folders")
    p.add_argument("--data", type=Path, default=ROOT / "build" / "data", help="data folder (default build/data)")
    p.add_argument("--models", type=Path, default=ROOT / "build" / "models" / models, help="model folder")
    p.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")


def ensure_data(name: str, folder: Path) -> Path:
    """The trial folder of data set ``name``, written when missing."""
    out = folder / name
    if (out / "manifest.json").exists():
        return out
    from dmp_recognition.datasets.trials import write_trials

    if name == "lasa":
        from dmp_recognition.datasets.lasa import load_lasa

        trial_set = load_lasa()
    else:
        generator, seed = name.rsplit("_", 1)
        if generator == "reaching":
            from dmp_recognition.datasets.reaching import generate_reaching as generate
        else:
            from dmp_recognition.datasets.reaching_alt import generate_reaching_alt as generate
        trial_set = generate(seed=int(seed))
    write_trials(out, trial_set)
    return out


def run(cmd: list[str]) -> float:
    """Run ``cmd`` (a module CLI of this package), wall seconds; exits with its output on failure."""
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    return time.perf_counter() - t


def measure(name: str, width: int, args) -> dict:
    """Train (unless present) and compare one (data set, width); the row of figures."""
    data = ensure_data(name, args.data)
    model = args.models / f"{name}_h{width}"
    train_s = None
    if args.retrain or not (model / "deployment.json").exists():
        source = ["--lasa"] if name == "lasa" else ["--data", str(data)]
        train_s = run(
            ["dmp_recognition.cli.train", *source, "--out", str(model), "--hidden", str(width), str(width), "--quiet"]
            + (["--force"] if model.exists() else [])
        )
    row = {"set": name, "width": width, "train_s": train_s}
    row.update(compare_row(data, model, args.models / "compare" / f"{name}_h{width}"))
    return row


def compare_row(data: Path, model: Path, report: Path) -> dict:
    """``compare --mode deployed`` of the deployed folder ``model`` on the test split of ``data`` (report written
    to ``report``): the library the folder chose, (test HM, forced accuracy at 100 %) of the deployed mode, 1-NN
    DTW and k-NN, and whether the target holds (HM above both baselines, forced at most 2 points below DTW's)."""
    run(
        ["dmp_recognition.cli.compare", "--data", str(data), "--model", str(model), "--mode", "deployed"]
        + ["--out", str(report), "--quiet"]
    )
    methods = json.loads((report / "report.json").read_text())["own"]["methods"]
    deployed = next(v for k, v in methods.items() if k.startswith("deployed"))

    def fig(m):
        return m["test"]["hm"], m["forced"]["1.0"]

    row = {"library": json.loads((model / "deployment.json").read_text())["deployed"]["library"]}
    row["deployed"], row["dtw"], row["knn"] = fig(deployed), fig(methods["1-NN DTW"]), fig(methods["k-NN Euclidean"])
    row["met"] = bool(
        row["deployed"][0] > max(row["dtw"][0], row["knn"][0]) and row["deployed"][1] >= row["dtw"][1] - 0.02
    )
    return row


def main() -> None:
    args = _args()
    sets = [s for s in args.sets if not (args.no_lasa and s == "lasa")]
    print("set                 width  train s  library    deployed HM / forced  DTW HM / forced  k-NN HM  met")
    rows = []
    for name in sets:
        for width in args.widths:
            r = measure(name, width, args)
            rows.append(r)
            t = "   (kept)" if r["train_s"] is None else f"{r['train_s']:9.0f}"
            dep, dtw = r["deployed"], r["dtw"]
            print(
                f"{name:19s} {width:5d} {t} {r['library']:10s} {dep[0]:11.3f} / {100 * dep[1]:5.1f} %"
                f" {dtw[0]:7.3f} / {100 * dtw[1]:5.1f} % {r['knn'][0]:8.3f}  {'yes' if r['met'] else 'no'}",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
