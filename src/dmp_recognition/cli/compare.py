"""Compare recognizer modes and baselines on the reaching set, its stress variants and LASA; write the report
(markdown + JSON + figures + calibration files) to docs/comparison/.

Example::

    python -m dmp_recognition.cli.compare                    # regenerates docs/comparison/
    python -m dmp_recognition.cli.compare --out /tmp/cmp --no-lasa

Models are the reproduction's (build/models/reaching_paper, build/models/lasa_paper; trained if missing) and, for
the modes, trajectory fine-tuned libraries (``BehaviourLibrary(rollout_epochs=200)``, build/models/reaching_rollout200,
build/models/lasa_rollout200; trained if missing: ~35 s for reaching, ~13 min for LASA on 2 busy cores); the method
names of the modes on the fine-tuned library end in " +ft". Paper mode always runs on the reproduction's library.
The protocol (operating points chosen on held-out training demonstrations only) is in
:mod:`dmp_recognition.evaluation.comparison`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from dmp_recognition.cli.common import run_cli

HORIZONS = (3, 5, 10, 15)
FIT_HORIZON = 15  # frames: horizon of the long-horizon fit gate measured next to the reject option
FINETUNE_EPOCHS = 200  # trajectory fine-tuning of the second library (BehaviourLibrary(rollout_epochs=...))
PRIOR_WEIGHTS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0)  # onset-prior weights tried on the chosen re-anchored horizon
PRIOR_MIN_GAIN = 0.01  # validation HM the onset prior must add to be adopted
STRESS_DRAWS = 5  # draws of each random stress variant (speed, noise, dropout)
SHARED_TEMPOS = (0.75, 1.0, 1.33)  # tempo grid shared by every hypothesis (re-anchored variants)


def within_cost_target(method: str) -> bool:
    """False for the modes whose per-frame update exceeds issue 7's cost target (200 us for 6 hypotheses, 5 ms for
    1,000; ``python bench/bench_modes_update.py --horizons 3 --clock cpu``): the 5-tempo grid of ``tempo`` (11.8 ms
    for 1,002 hypotheses) and the shared 3-tempo grid with RK4 (``... tempo-shared``, 6.2 ms; with the midpoint
    integrator, ``... tempo-shared midpoint``, 3.3 ms, it is within). They are measured and reported, but not chosen
    as the best mode."""
    return not (method.startswith("tempo") or method.endswith("tempo-shared"))


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the comparison CLI."""
    p = argparse.ArgumentParser(prog="compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="docs/comparison", help="report folder (default: docs/comparison)")
    p.add_argument("--models", default="build/models", help="model cache folder (default: build/models)")
    p.add_argument("--no-lasa", action="store_true", help="skip LASA")
    p.add_argument("--no-stress", action="store_true", help="skip the stress variants")
    p.add_argument("--no-finetuned", action="store_true",
                   help="run the modes on the reproduction's library only (no trajectory fine-tuned library)")
    p.add_argument("--stress-draws", type=int, default=STRESS_DRAWS,
                   help=f"independent draws of each random stress variant (default: {STRESS_DRAWS})")
    p.add_argument("--seed", type=int, default=2010, help="data seed (default: 2010)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _fmt(x, pct=True) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{100 * x:.1f} %" if pct else f"{x:.3f}"


def run_dataset(name: str, libs: dict, train, test, out: Path, stress_sets: dict | None, progress: bool,
                leave_out: bool) -> dict:
    """Every mode and baseline on one data set; returns the JSON-able section (figures written to ``out``).

    ``libs`` maps a library tag to a fitted library: ``""`` is the reproduction's (regression on eq. 5 targets,
    required; paper mode always runs on it), ``" +ft"`` the trajectory fine-tuned one (optional). Every mode is
    run on every library; the method name carries the tag.
    """
    import numpy as np

    from dmp_recognition.baselines import DTWNearestNeighbour, EuclideanKNN, GaussianPrefix
    from dmp_recognition.evaluation import comparison as cmp
    from dmp_recognition.evaluation import figures
    from dmp_recognition.recognition.likelihood import (
        ResidualNoiseModel,
        collect_residuals,
        episode_from_trial,
        fit_temperature,
    )
    from dmp_recognition.recognition.modes import make_recognizer
    from dmp_recognition.recognition.onset_prior import OnsetPrior
    from dmp_recognition.recognition.reanchored import ReanchoredRollout
    from dmp_recognition.recognition.rest_check import RestCheck
    from dmp_recognition.recognition.tempo import DEFAULT_TEMPOS

    t_start = time.perf_counter()
    lib = libs[""]
    fit_trials, val = cmp.validation_split(lib, train)
    for tag, lb in libs.items():  # same held-out demonstrations, or the protocol would leak
        if cmp.validation_split(lb, train)[1] != val:
            raise ValueError(f"library {tag!r} holds out other validation demonstrations than the paper library")
    inf = math.inf
    sec: dict = {"train": len(train), "validation": len(val), "test": len(test), "methods": {}, "horizon": {},
                 "progress_bins": {}, "libraries": {tag or "regression": lb.metadata()["hyperparameters"]
                                                    for tag, lb in libs.items()}}
    records: dict = {}
    facs: dict = {}  # method -> (library, factory of recognizers with threshold inf), for stress / leave-one-out

    def mode_run(lb, factory, scale=1.0):
        rv = cmp.scaled(cmp.mode_records(factory(lb), val), scale)
        rt = cmp.scaled(cmp.mode_records(factory(lb), test), scale)
        return rv, rt

    def noise_for(lb, H, bins=1, trials=None):
        eps = [episode_from_trial(t) for t in (val if trials is None else trials)]
        res = collect_residuals(lb, eps, lambda: ReanchoredRollout(horizon=H, dt=1.0 / 30.0))
        return ResidualNoiseModel.fit(res, dim=lb.dim_, progress_bins=bins, max_lead=H,
                                      policy={"name": "reanchored", "horizon": H, "leads": "all"})

    def paper_factory(lb):
        return make_recognizer(lb, "paper", threshold=inf)

    # paper mode: at the paper's 1.9 and at its own validation optimum (reproduction library only)
    pv, pt = mode_run(lib, paper_factory)
    sec["methods"]["paper (Upsilon 1.9)"] = cmp.method_result("paper (Upsilon 1.9)", pv, pt, threshold=1.9)
    sec["methods"]["paper"] = cmp.method_result("paper", pv, pt)
    records["paper"] = (pv, pt)
    facs["paper"] = (lib, paper_factory)

    def calibration(lb, H, bins=1, tempos=(1.0,)):
        nm = noise_for(lb, H, bins)

        def fac(lb2):
            return make_recognizer(lb2, "tempo" if len(tempos) > 1 else "calibrated", calibration=nm,
                                   threshold=inf, **({"tempos": tempos} if len(tempos) > 1 else {}))

        rv = cmp.mode_records(fac(lb), val)
        T = fit_temperature([r.errors for r in rv], [r.labels.index(tuple(r.true_label)) for r in rv])
        nm.temperature = T  # from here on fac(...) recognizers score at temperature T (online = offline)
        nm.report = {"fitted_on": f"{len(val)} held-out training demonstrations", "temperature": T}
        rt = cmp.mode_records(fac(lb), test)
        return nm, cmp.scaled(rv, T), rt, fac

    best = {}
    noises = {}
    prior = OnsetPrior.fit(fit_trials, behaviours=lib.behaviours_)  # the gradient-training demonstrations only
    sec["onset_prior"] = {"model": prior.to_dict(), "libraries": {}}
    for tag, lb in libs.items():
        if tag:  # paper mode on the fine-tuned library, for reference
            m = f"paper{tag}"
            pv2, pt2 = mode_run(lb, paper_factory)
            sec["methods"][m] = cmp.method_result(m, pv2, pt2)
            records[m] = (pv2, pt2)
        for kind in ("reanchored", "calibrated"):
            rows = []
            for H in HORIZONS:
                if kind == "reanchored":
                    def fac(lb2, H=H):
                        return make_recognizer(lb2, "reanchored", horizon=H, threshold=inf)

                    rv, rt = mode_run(lb, fac)
                    extra = {}
                else:
                    nm, rv, rt, fac = calibration(lb, H)
                    extra = {"noise": nm}
                res = cmp.method_result(f"{kind}{tag} H={H}", rv, rt, params={"horizon": H})
                rows.append((res, rv, rt, fac, extra))
            sec["horizon"][kind + tag] = [{"horizon": r[0]["params"]["horizon"],
                                           "validation_hm": r[0]["validation"]["hm"], "threshold": r[0]["threshold"],
                                           "test": r[0]["test"], "oracle_hm": r[0]["oracle"]["hm"]} for r in rows]
            chosen = max(rows, key=lambda r: r[0]["validation"]["hm"])
            chosen[0]["name"] = kind + tag
            sec["methods"][kind + tag] = chosen[0]
            records[kind + tag] = (chosen[1], chosen[2])
            best[kind + tag] = chosen
            facs[kind + tag] = (lb, chosen[3])

        # onset prior on the chosen re-anchored configuration: weights tried offline on validation (exactly the
        # online scores, cmp.with_onset_prior); adopted only if the validation HM gains PRIOR_MIN_GAIN
        ra = "reanchored" + tag
        H_ra = best[ra][0]["params"]["horizon"]
        rv0 = records[ra][0]
        trial_rows = [{"weight": 0.0, "validation_hm": sec["methods"][ra]["validation"]["hm"]}]
        for w in PRIOR_WEIGHTS:
            vh = cmp.choose_threshold(cmp.with_onset_prior(rv0, val, prior, w))["hm"]
            trial_rows.append({"weight": w, "validation_hm": vh})
        top = max(trial_rows, key=lambda r: r["validation_hm"])
        adopted = top["validation_hm"] >= trial_rows[0]["validation_hm"] + PRIOR_MIN_GAIN
        sec["onset_prior"]["libraries"][ra] = {"horizon": H_ra, "weights": trial_rows, "adopted": adopted,
                                              "weight": top["weight"] if adopted else 0.0}
        if adopted:
            mp = f"{ra} +prior"

            def fac_p(lb2, H=H_ra, w=top["weight"]):
                return make_recognizer(lb2, "reanchored", horizon=H, threshold=inf, onset_prior=prior,
                                       onset_prior_weight=w)

            rvp, rtp = mode_run(lb, fac_p)
            sec["methods"][mp] = cmp.method_result(mp, rvp, rtp, params={"horizon": H_ra,
                                                                         "onset_prior_weight": top["weight"]})
            records[mp] = (rvp, rtp)
            best[mp] = (sec["methods"][mp], rvp, rtp, fac_p, {})
            facs[mp] = (lb, fac_p)

        # integrator and one tempo for the observed person (a tempo grid shared by every hypothesis) on the chosen
        # re-anchored horizon; variants over the per-frame cost target are measured but never chosen
        for integrator, tempos in (("midpoint", (1.0,)), ("rk4", SHARED_TEMPOS), ("midpoint", SHARED_TEMPOS)):
            vname = ra + (" tempo-shared" if len(tempos) > 1 else "") + (
                " midpoint" if integrator == "midpoint" else "")

            def fac_v(lb2, H=H_ra, integrator=integrator, tempos=tempos):
                return make_recognizer(lb2, "reanchored", horizon=H, threshold=inf, integrator=integrator,
                                       tempos=tempos, tempo_pooling="shared")

            rvv, rtv = mode_run(lb, fac_v)
            sec["methods"][vname] = cmp.method_result(vname, rvv, rtv, params={
                "horizon": H_ra, "integrator": integrator,
                **({"tempos": list(tempos), "tempo_pooling": "shared"} if len(tempos) > 1 else {})})
            records[vname] = (rvv, rtv)
            facs[vname] = (lb, fac_v)

        # progress bins (calibrated, chosen horizon): keep only if the validation HM improves
        cal = "calibrated" + tag
        H_cal = best[cal][0]["params"]["horizon"]
        nm3, rv3, rt3, fac3 = calibration(lb, H_cal, bins=3)
        res3 = cmp.method_result(f"{cal} (3 progress bins)", rv3, rt3, params={"horizon": H_cal, "progress_bins": 3})
        sec["progress_bins"][cal] = {"1": sec["methods"][cal]["validation"]["hm"], "3": res3["validation"]["hm"],
                                     "test_hm_3": res3["test"]["hm"]}
        if res3["validation"]["hm"] > sec["methods"][cal]["validation"]["hm"]:
            res3["name"] = cal
            sec["methods"][cal] = res3
            records[cal] = (rv3, rt3)
            best[cal] = (res3, rv3, rt3, fac3, {"noise": nm3})
            facs[cal] = (lb, fac3)
        noises[tag] = best[cal][4]["noise"]

        # tempo grid on the calibrated configuration
        tm = "tempo" + tag
        nmt, rvt, rtt, fact = calibration(lb, H_cal, bins=noises[tag].progress_bins, tempos=DEFAULT_TEMPOS)
        sec["methods"][tm] = cmp.method_result(tm, rvt, rtt, params={"horizon": H_cal, "tempos": list(DEFAULT_TEMPOS)})
        records[tm] = (rvt, rtt)
        best[tm] = (sec["methods"][tm], rvt, rtt, fact, {"noise": nmt})
        facs[tm] = (lb, fact)

    # the best mode (every mode on every library, among those within the per-frame cost target): by validation HM;
    # with stress variants, by the validation HM averaged over the clean validation trials and their four stress
    # variants (the same transformations, one draw, at the clean operating point): robust selection on validation
    mode_rows = [m for m in sec["methods"] if m.split(" ")[0].split("+")[0] in ("reanchored", "calibrated", "tempo")
                 and within_cost_target(m)]
    score = {m: sec["methods"][m]["validation"]["hm"] for m in mode_rows}
    if stress_sets:
        from dmp_recognition.evaluation.stress import stress_variants

        val_stress = stress_variants(val)
        sel = {}
        for m in mode_rows:
            lb_m, fac_m = facs[m]
            th = sec["methods"][m]["threshold"]
            hms = {v: cmp.summarise(cmp.mode_records(fac_m(lb_m), trials, onset_delay=delay), th)["hm"]
                   for v, (trials, delay) in val_stress.items()}
            hms = {k: (0.0 if not math.isfinite(x) else x) for k, x in hms.items()}
            score[m] = (sec["methods"][m]["validation"]["hm"] + sum(hms.values())) / (1 + len(hms))
            sel[m] = {"clean": sec["methods"][m]["validation"]["hm"], **hms, "mean": score[m]}
        sec["selection"] = {"rule": "validation HM averaged over the clean validation trials and their stress variants",
                            "modes": sel}
    else:
        sec["selection"] = {"rule": "validation HM", "modes": {m: {"clean": score[m], "mean": score[m]}
                                                               for m in mode_rows}}
    best_mode = max(mode_rows, key=lambda m: score[m])
    best_lib = facs[best_mode][0]
    best_tag = next(tag for tag, lb in libs.items() if lb is best_lib)

    # reject option on the best mode: the fit statistic needs a noise model at the best mode's horizon; with a
    # Euclidean score (reanchored) the noise model only provides the fit, the scores stay Euclidean
    H_best = sec["methods"][best_mode]["params"]["horizon"]
    euclid = best_mode.startswith("reanchored")

    w_best = sec["methods"][best_mode]["params"].get("onset_prior_weight", 0.0)
    bp = sec["methods"][best_mode]["params"]
    best_dyn = {"integrator": bp.get("integrator", "rk4"), "tempos": tuple(bp.get("tempos", (1.0,))),
                "tempo_pooling": bp.get("tempo_pooling", "hypothesis")}

    def reject_factory(lb_sub, nm, rest=None):
        def fac(lb2):
            return make_recognizer(lb2, "reject", calibration=nm, threshold=inf, reject_threshold=inf,
                                   horizon=H_best, score="euclidean" if euclid else "nll",
                                   onset_prior=prior if w_best else None, onset_prior_weight=w_best,
                                   rest_check=rest, **best_dyn)
        return fac

    if euclid:
        nm_rej = noise_for(best_lib, H_best)
        rej_v = cmp.mode_records(reject_factory(best_lib, nm_rej)(best_lib), val)
        rej_t = cmp.mode_records(reject_factory(best_lib, nm_rej)(best_lib), test)
    else:
        nm_rej = best[best_mode][4]["noise"]
        rej_v, rej_t = records[best_mode]
    c = cmp.reject_threshold_from(rej_v)
    rv_r, rt_r = cmp.with_reject(rej_v, c), cmp.with_reject(rej_t, c)
    sec["methods"]["reject"] = cmp.method_result("reject", rv_r, rt_r, params={
        "on": best_mode, "reject_threshold": c, "horizon": H_best, "score": "euclidean" if euclid else "nll",
        **({"onset_prior_weight": w_best} if w_best else {}),
        **({k: v for k, v in bp.items() if k in ("integrator", "tempos", "tempo_pooling")})})
    nm_rej.report["reject_threshold"] = c
    records["reject"] = (rv_r, rt_r)

    # baselines
    runs = {}
    for cls in (DTWNearestNeighbour, EuclideanKNN, GaussianPrefix):
        bv = cls().fit(fit_trials).records(val)
        full = cls().fit(train)
        bt = full.records(test)
        sec["methods"][cls.name] = cmp.method_result(cls.name, bv, bt)
        records[cls.name] = (bv, bt)
        runs[cls.name] = full

    sec["best_mode"] = best_mode
    noise = noises[best_tag]
    sec["noise_model"] = noise.to_dict()
    cal_best = "calibrated" + best_tag
    sec["reliability"] = {"calibrated": cmp.reliability(records[cal_best][1]),
                          "paper": cmp.reliability(records["paper"][1])}

    # rest check with every behaviour known (rest points from the gradient-training demonstrations, threshold from
    # the held-out ones): how many known test motions it would wrongly reject at their end
    rest_full = RestCheck.fit(fit_trials, behaviours=lib.behaviours_)
    rest_full.calibrate(val)
    rest_stats = [rest_full.statistic(t) for t in test]
    sec["rest_check"] = {"model": rest_full.to_dict(), "threshold_m": rest_full.threshold,
                         "test_ended_rejected": sum(x > rest_full.threshold for x in rest_stats) / len(rest_stats),
                         "test_max_m": float(max(rest_stats))}

    # leave one behaviour out: the reject option must reject (or decide late) the unknown behaviour's trials
    if leave_out:
        rows = []
        for b in lib.behaviours_:
            known_b = [x for x in best_lib.behaviours_ if x != b]
            sub = cmp.library_subset(best_lib, known_b)
            known_val = [t for t in val if t.behaviour != b]
            nm_sub = noise_for(sub, H_best, trials=known_val) if euclid else nm_rej
            rc = RestCheck.fit([t for t in fit_trials if t.behaviour != b], behaviours=known_b)
            rc.calibrate(known_val)
            fac = reject_factory(sub, nm_sub, rc)
            rv = cmp.mode_records(fac(sub), known_val)
            rt = cmp.with_rest_check(cmp.mode_records(fac(sub), test), rc.threshold)
            cb = cmp.reject_threshold_from(rv)
            th = sec["methods"][best_mode]["threshold"]
            unknown = [r for r in rt if r.true_label[0] == b]
            known = [r for r in rt if r.true_label[0] != b]
            pv_sub = cmp.mode_records(make_recognizer(cmp.library_subset(lib, [x for x in lib.behaviours_ if x != b]),
                                                      "paper", threshold=inf), [t for t in test if t.behaviour == b])
            row = {}
            if FIT_HORIZON > H_best:  # long-horizon fit gate: decide with the H_best scores, gate with H = 15
                nm_long = noise_for(sub, FIT_HORIZON, trials=known_val)
                nm_long.temperature = nm_sub.temperature

                def fac_long(lb2, nm_long=nm_long):
                    return make_recognizer(lb2, "reject", calibration=nm_long, threshold=inf, reject_threshold=inf,
                                           horizon=FIT_HORIZON, score_horizon=H_best,
                                           score="euclidean" if euclid else "nll",
                                           onset_prior=prior if w_best else None, onset_prior_weight=w_best,
                                           **best_dyn)

                rv_l = cmp.mode_records(fac_long(sub), known_val)
                rt_l = cmp.mode_records(fac_long(sub), test)
                cl = cmp.reject_threshold_from(rv_l)
                row = {"long_fit": {
                    "fit_horizon": FIT_HORIZON, "reject_threshold": cl,
                    "unknown": cmp.reject_outcome(cmp.with_reject([r for r in rt_l if r.true_label[0] == b], cl), th),
                    "known": cmp._slim(cmp.summarise(cmp.with_reject([r for r in rt_l if r.true_label[0] != b], cl),
                                                     th)),
                    "known_flagged": cmp.reject_outcome(cmp.with_reject(
                        [r for r in rt_l if r.true_label[0] != b], cl), th)["flagged"]}}
            rows.append({"left_out": b, "reject_threshold": cb, "rest_threshold": rc.threshold, **row,
                         "known_ended_rejected": sum(r.ended_rejected() for r in known) / len(known),
                         "known_flagged": cmp.reject_outcome(cmp.with_reject(known, cb), th)["flagged"],
                         "unknown_with_reject": cmp.reject_outcome(cmp.with_reject(unknown, cb), th),
                         "unknown_without_reject": cmp.reject_outcome(unknown, th),
                         "unknown_paper_mode": cmp.reject_outcome(pv_sub, 1.9),
                         "known_with_reject": cmp._slim(cmp.summarise(cmp.with_reject(known, cb), th)),
                         "known_without_reject": cmp._slim(cmp.summarise(known, th))})
        sec["leave_one_out"] = rows

    # stress variants (operating points unchanged)
    if stress_sets:
        sec["stress"] = {}
        for sname, draws in stress_sets.items():
            row = {}

            def put(label, clean_records, stressed_draws, th, row=row):
                sums = [cmp.summarise(d, th) for d in stressed_draws]
                row[label] = {k: float(np.mean([x[k] for x in sums])) for k in ("accuracy", "earliness_all", "hm")}
                row[label]["paired"] = cmp.paired_change_draws(clean_records, stressed_draws, th)

            for m, (lb, fac) in facs.items():
                rts = [cmp.mode_records(fac(lb), trials, onset_delay=delay) for trials, delay in draws]
                for label, th in ((m, sec["methods"][m]["threshold"]),) + (
                        (("paper (Upsilon 1.9)", 1.9),) if m == "paper" else ()):
                    put(label, records[m][1], rts, th)
            rts = [cmp.with_reject(cmp.mode_records(reject_factory(best_lib, nm_rej)(best_lib), trials,
                                                    onset_delay=delay), c) for trials, delay in draws]
            put("reject", records["reject"][1], rts, sec["methods"]["reject"]["threshold"])
            for bname in (DTWNearestNeighbour.name, EuclideanKNN.name, GaussianPrefix.name):
                put(bname, records[bname][1], [runs[bname].records(trials, delay) for trials, delay in draws],
                    sec["methods"][bname]["threshold"])
            sec["stress"][sname] = row

    # figures
    prefix = f"{name}_"
    forced = {m: r["forced"] for m, r in sec["methods"].items() if m != "paper (Upsilon 1.9)"}
    files = {"forced": figures.forced_accuracy_figure(forced, out / f"{prefix}forced_accuracy.png",
                                                      title=f"{name}: accuracy forced at a fraction of the motion"),
             "tradeoff": figures.tradeoff_figure({m: r["test_sweep"] for m, r in sec["methods"].items()
                                                  if m not in ("paper (Upsilon 1.9)",)},
                                                 out / f"{prefix}tradeoff.png",
                                                 title=f"{name}: accuracy vs earliness along each threshold sweep "
                                                       "(test)"),
             "horizon": horizon_figure(sec["horizon"], out / f"{prefix}horizon.png", name),
             "reliability": reliability_figure(sec["reliability"], out / f"{prefix}reliability.png", name)}
    sec["files"] = {k: v.name for k, v in files.items()}
    sec["noise"] = noise
    sec["reject_noise"] = nm_rej
    sec["prior"] = prior
    sec["rest"] = rest_full
    sec["best_library"] = best_tag.strip() or "regression"
    sec["seconds"] = time.perf_counter() - t_start
    return sec


def horizon_figure(rows: dict, path: Path, name: str) -> Path:
    """Test A, E (all decisions) and HM against the horizon H at the validation-chosen threshold."""
    import matplotlib.pyplot as plt

    from dmp_recognition.evaluation.figures import _save

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = ("--", "-", ":", "-.")
    for k, (kind, kind_rows) in enumerate(rows.items()):
        style = styles[k % len(styles)]
        H = [r["horizon"] for r in kind_rows]
        ax.plot(H, [100 * r["test"]["accuracy"] for r in kind_rows], "o" + style, color="C0", label=f"{kind} A")
        ax.plot(H, [100 * r["test"]["earliness_all"] for r in kind_rows], "s" + style, color="C3",
                label=f"{kind} E")
        ax.plot(H, [100 * r["test"]["hm"] for r in kind_rows], "^" + style, color="C2", label=f"{kind} HM x100")
    ax.set_xlabel("horizon H (frames predicted ahead)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{name}: horizon trade-off (test, threshold chosen on validation)")
    fig.tight_layout()
    return _save(fig, path)


def reliability_figure(rel: dict, path: Path, name: str) -> Path:
    """Reliability diagram: accuracy of the top hypothesis against its signal, every observed test frame."""
    import matplotlib.pyplot as plt

    from dmp_recognition.evaluation.figures import _save

    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    for label, r in rel.items():
        ax.plot([b["confidence"] for b in r["bins"]], [b["accuracy"] for b in r["bins"]], "o-",
                label=f"{label} (ECE {r['ece']:.3f})")
    ax.set_xlabel("top signal (posterior of the best hypothesis)")
    ax.set_ylabel("fraction of frames where it is the true one")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{name}: reliability of the signals (test)")
    fig.tight_layout()
    return _save(fig, path)


def markdown(report: dict) -> str:
    """The comparison report as markdown."""
    from dmp_recognition.evaluation import comparison as cmp

    L = ["# Recognizer modes and baselines, side by side", "",
         f"Generated by `{report['command']}` on {report['date']} in {report['seconds']:.0f} s.", "",
         "Protocol: same train/test trials for every method. Every operating point (threshold, horizon, progress "
         "bins, reject threshold) is chosen on the library's held-out training demonstrations (its early-stopping "
         "validation split); the noise model and its temperature are fitted on them too; baselines choose their "
         "threshold fitted on the other training trials. Test optima (oracle) are shown for reference only.", ""]
    for name, sec in report["datasets"].items():
        L += [f"## {name}", "", f"{sec['train']} training trials ({sec['validation']} of them the validation split), "
              f"{sec['test']} test trials. Best mode: **{sec['best_mode']}** (by the selection rule, among the "
              "modes within "
              "the per-frame cost target of 5 ms for 1,000 hypotheses: `tempo` (5 tempos, 11.8 ms for 1,002) and "
              "`tempo-shared` with RK4 (3 tempos, 6.2 ms) are shown but not chosen; bench/bench_modes_update.py).",
              ""]
        if "selection" in sec and len(next(iter(sec["selection"]["modes"].values()))) > 2:
            sel = sec["selection"]["modes"]
            cols = [k for k in next(iter(sel.values())) if k not in ("clean", "mean")]
            L += [f"Selection rule: {sec['selection']['rule']} (chosen on validation only; the test columns below "
                  "are never used for a choice).", "",
                  "| mode | val HM clean | " + " | ".join(f"val HM {c}" for c in cols) + " | mean |",
                  "|---|---|" + "---|" * len(cols) + "---|"]
            for m, r in sorted(sel.items(), key=lambda kv: -kv[1]["mean"]):
                L.append(f"| {'**' + m + '**' if m == sec['best_mode'] else m} | {r['clean']:.3f} | "
                         + " | ".join(f"{r[c]:.3f}" for c in cols) + f" | {r['mean']:.3f} |")
            L.append("")
        L += ["| method | parameters | threshold | A | E (correct) | E (all) | HM | decided | val HM | oracle HM |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for m, r in sec["methods"].items():
            t = r["test"]
            params = ", ".join(f"{k}={v}" for k, v in r["params"].items() if k != "tempos")
            L.append(f"| {m} | {params} | {r['threshold']:.4g} | {_fmt(t['accuracy'])} | "
                     f"{_fmt(t['earliness_correct'])} | {_fmt(t['earliness_all'])} | {_fmt(t['hm'], False)} | "
                     f"{t['decided']}/{t['trials']} | {_fmt((r['validation'] or {}).get('hm'), False)} | "
                     f"{_fmt(r['oracle']['hm'], False)} |")
        L += ["", "Accuracy-first operating point: the threshold with the highest validation accuracy among those "
              f"deciding at <= {100 * cmp.EARLINESS_BUDGET:.0f} % of the motion on average (validation), applied "
              "to the test trials:", "",
              "| method | threshold | A | E (all) | HM | val A | val E |", "|---|---|---|---|---|---|---|"]
        for m, r in sec["methods"].items():
            b = r.get("within_budget")
            if b is None or m == "paper (Upsilon 1.9)":
                continue
            t, v = b["test"], b["validation"]
            L.append(f"| {m} | {b['threshold']:.4g} | {_fmt(t['accuracy'])} | {_fmt(t['earliness_all'])} | "
                     f"{_fmt(t['hm'], False)} | {_fmt(v['accuracy'])} | {_fmt(v['earliness_all'])} |")
        L += ["", f"![forced]({sec['files']['forced']})", "", f"![tradeoff]({sec['files']['tradeoff']})", "",
              "### Horizon trade-off (test at the validation-chosen threshold)", "",
              "| mode | H | val HM | A | E (all) | HM |", "|---|---|---|---|---|---|"]
        for kind, rows in sec["horizon"].items():
            for r in rows:
                L.append(f"| {kind} | {r['horizon']} | {_fmt(r['validation_hm'], False)} | "
                         f"{_fmt(r['test']['accuracy'])} | {_fmt(r['test']['earliness_all'])} | "
                         f"{_fmt(r['test']['hm'], False)} |")
        L += ["", f"![horizon]({sec['files']['horizon']})", ""]
        if "onset_prior" in sec:
            pm = sec["onset_prior"]["model"]
            L += ["### Onset prior", "",
                  "Each hypothesis starts with weight x 0.5 |(x0 - g - mu_b) / sigma|^2 (nats): where behaviour b "
                  "starts relative to its object (mode parameters `onset_prior`, `onset_prior_weight`; "
                  "dmp_recognition.recognition.onset_prior), fitted on the gradient-training demonstrations "
                  f"(pooled sigma {', '.join(f'{100 * s_:.1f}' for s_ in pm['sigma_m'])} cm per axis). Weights are "
                  "tried on the chosen re-anchored horizon; the prior is adopted only if it adds at least "
                  f"{PRIOR_MIN_GAIN} validation HM.", "",
                  "| mode | H | validation HM by weight | adopted |", "|---|---|---|---|"]
            for m, r in sec["onset_prior"]["libraries"].items():
                L.append(f"| {m} | {r['horizon']} | " + ", ".join(
                    f"{w['weight']:g}: {w['validation_hm']:.3f}" for w in r["weights"]) +
                    f" | {'weight ' + format(r['weight'], 'g') if r['adopted'] else 'no'} |")
            L.append("")
        for cal, pb in sec["progress_bins"].items():
            L.append(f"Progress bins of the noise model ({cal}): validation HM {pb['1']:.3f} with 1 bin, "
                     f"{pb['3']:.3f} with 3 (kept: {3 if pb['3'] > pb['1'] else 1}).")
        L += ["",
              "### Calibration", "",
              f"Temperature {sec['noise_model']['temperature']:.4g}. Expected calibration error of the top signal "
              f"over every observed test frame: calibrated {sec['reliability']['calibrated']['ece']:.3f}, "
              f"paper mode {sec['reliability']['paper']['ece']:.3f}.", "",
              f"![reliability]({sec['files']['reliability']})", ""]
        if "rest_check" in sec:
            rc = sec["rest_check"]
            L += ["### Rest check", "",
                  "When a motion ends, \"no known action\" if the hand rests farther than the threshold from every "
                  "hypothesis' demonstrated rest point (object-centred mean of the last trimmed frame of its "
                  "gradient-training demonstrations; threshold = the largest statistic of the held-out "
                  "demonstrations + 1 cm; mode parameter `rest_check`, dmp_recognition.recognition.rest_check). "
                  f"With every behaviour known: threshold {100 * rc['threshold_m']:.1f} cm; test motions ended "
                  f"rejected {_fmt(rc['test_ended_rejected'])} (largest test statistic {100 * rc['test_max_m']:.1f} "
                  "cm). The check is blind to behaviours that end at the same place (on LASA every shape ends at the "
                  "origin).", ""]
        if "leave_one_out" in sec:
            L += ["### Reject option: one behaviour left out of the library", "",
                  "Per left-out behaviour, on the test trials: the reject option during the motion (fit statistic) "
                  "and the rest check at its end (rest points and threshold from the known behaviours' training "
                  "demonstrations only). \"safe\" = issue 7's criterion: rejected before a decision, ended "
                  "rejected (a decision is then retracted), decided after 50 % of the motion, or never decided.", "",
                  "| left out | reject thr. | rest thr. | unknown: rejected | unknown: decided (<=50 %) | "
                  "unknown: ended rejected | unknown: safe | unknown: safe, rest check only | unknown decided, "
                  "no reject | unknown decided, paper | known: ended rejected | known A / HM with reject | "
                  "known A / HM without |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
            for r in sec["leave_one_out"]:
                u, u0, up = r["unknown_with_reject"], r["unknown_without_reject"], r["unknown_paper_mode"]
                kr, k0 = r["known_with_reject"], r["known_without_reject"]
                L.append(f"| {r['left_out']} | {r['reject_threshold']:.3g} | {100 * r['rest_threshold']:.1f} cm | "
                         f"{_fmt(u['rejected'])} | {_fmt(u['decided'])} ({_fmt(u['decided_early'])}) | "
                         f"{_fmt(u['ended_rejected'])} | {_fmt(u['safe'])} | {_fmt(u0['safe'])} | "
                         f"{_fmt(u0['decided'])} | "
                         f"{_fmt(up['decided'])} | {_fmt(r['known_ended_rejected'])} | "
                         f"{_fmt(kr['accuracy'])} / {_fmt(kr['hm'], False)} | "
                         f"{_fmt(k0['accuracy'])} / {_fmt(k0['hm'], False)} |")
            L.append("")
            if any("long_fit" in r for r in sec["leave_one_out"]):
                H = next(r["long_fit"]["fit_horizon"] for r in sec["leave_one_out"] if "long_fit" in r)
                L += [f"Long-horizon fit gate (measured, not adopted unless it helps): decisions from the same "
                      f"H = {sec['methods']['reject']['params']['horizon']} scores, the fit statistic from the "
                      f"predictions of leads 1..{H} (mode 'reject' with horizon={H}, score_horizon="
                      f"{sec['methods']['reject']['params']['horizon']}), threshold calibrated the same way on the "
                      "known held-out demonstrations. \"flagged\" = the fit exceeds the threshold at any frame, "
                      "before or after the decision: rejected or retracted with the reject mode's `retract=True` "
                      "(default False: a decision stands).",
                      "", "| left out | gate | reject thr. | unknown: rejected | unknown: decided (<=50 %) | "
                      "unknown: flagged | known: flagged | known A / HM |", "|---|---|---|---|---|---|---|---|"]
                for r in sec["leave_one_out"]:
                    u, kr = r["unknown_with_reject"], r["known_with_reject"]
                    L.append(f"| {r['left_out']} | H = {sec['methods']['reject']['params']['horizon']} | "
                             f"{r['reject_threshold']:.3g} | {_fmt(u['rejected'])} | {_fmt(u['decided'])} "
                             f"({_fmt(u['decided_early'])}) | {_fmt(u['flagged'])} | {_fmt(r['known_flagged'])} | "
                             f"{_fmt(kr['accuracy'])} / {_fmt(kr['hm'], False)} |")
                    if "long_fit" in r:
                        lf = r["long_fit"]
                        u, kr = lf["unknown"], lf["known"]
                        L.append(f"| {r['left_out']} | H = {H} | {lf['reject_threshold']:.3g} | "
                                 f"{_fmt(u['rejected'])} | {_fmt(u['decided'])} ({_fmt(u['decided_early'])}) | "
                                 f"{_fmt(u['flagged'])} | {_fmt(lf['known_flagged'])} | "
                                 f"{_fmt(kr['accuracy'])} / {_fmt(kr['hm'], False)} |")
                L.append("")
        if "stress" in sec:
            methods = list(next(iter(sec["stress"].values())))
            n_draws = max(v[m]["paired"]["draws"] for v in sec["stress"].values() for m in methods)
            L += ["### Stress variants (test trials; models and operating points unchanged)", "",
                  "Every variant is a transformation of the same test trials (same ids, "
                  "dmp_recognition.evaluation.stress): speed = the motion time-warped by a per-trial factor "
                  "drawn in [0.7, 1.4] (rests kept); noise = extra white noise, total marker noise SD x5; "
                  "dropout = extra occlusion bursts of 1-10 frames (a burst starts at a frame with probability "
                  "0.005, as in the generator, so few motions are hit); onset = episode started 3 frames late. "
                  f"The three random variants are drawn {n_draws} times with independent seeds "
                  "(`--stress-draws`); figures are means over the draws. Accuracy (change in points vs clean "
                  "+- its standard error over the draws) and HM per variant; the clean column is the test set "
                  "above.", "",
                  "| method | clean | " + " | ".join(sec["stress"]) + " |", "|---|" + "---|" * (len(sec["stress"]) + 1)]
            for m in methods:
                clean = sec["methods"][m]["test"]

                def cell(v, m=m, clean=clean):
                    pc = v[m]["paired"]
                    se = f" +- {100 * pc['change_se']:.1f}" if pc["draws"] > 1 else ""
                    return (f"{_fmt(v[m]['accuracy'])} ({100 * (v[m]['accuracy'] - clean['accuracy']):+.1f}{se}) "
                            f"{_fmt(v[m]['hm'], False)}")

                L.append(f"| {m} | {_fmt(clean['accuracy'])} ({_fmt(clean['hm'], False)}) | "
                         + " | ".join(cell(v) for v in sec["stress"].values()) + " |")
            L += ["", "Paired change on the same trials: trials lost / gained vs clean (mean per draw) and p: exact "
                  "McNemar for one draw; with several, Wilcoxon signed-rank over the trials of the per-trial change "
                  "averaged over the draws.", "",
                  "| method | " + " | ".join(sec["stress"]) + " |", "|---|" + "---|" * len(sec["stress"])]
            for m in methods:
                L.append(f"| {m} | " + " | ".join(
                    f"-{v[m]['paired']['lost']:.4g} / +{v[m]['paired']['gained']:.4g} (p {v[m]['paired']['p']:.2f})"
                    for v in sec["stress"].values()) + " |")
            L.append("")
    return "\n".join(L)


MODEL_FILES = {"noise": "calibration", "reject_noise": "reject_calibration", "prior": "onset_prior",
               "rest": "rest_check"}  # section key -> file stem: the JSON model files a data set's run writes


def save_model_files(sec: dict, out: Path, name: str) -> None:
    """Move the fitted noise models, onset prior and rest check out of ``sec`` into ``out/<stem>_<name>.json``."""
    for key, stem in MODEL_FILES.items():
        sec.pop(key).save(out / f"{stem}_{name}.json")


def main(argv: list | None = None) -> int:
    """Entry point."""
    from dmp_recognition.datasets.reaching import generate_reaching
    from dmp_recognition.evaluation import reproduction as rp

    a = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    out, models = Path(a.out), Path(a.models)
    out.mkdir(parents=True, exist_ok=True)
    report = {"command": "python -m dmp_recognition.cli.compare" + (" " + " ".join(argv) if argv else ""),
              "date": rp.now(), "datasets": {}}
    ts = generate_reaching(seed=a.seed)
    lib, _ = rp.load_or_train(models / "reaching_paper", ts.train, progress=not a.quiet)
    libs = {"": lib}
    if not a.no_finetuned:
        libs[" +ft"], _ = rp.load_or_train(models / f"reaching_rollout{FINETUNE_EPOCHS}", ts.train,
                                           progress=not a.quiet, rollout_epochs=FINETUNE_EPOCHS)
    stress = None
    if not a.no_stress:
        from dmp_recognition.evaluation.stress import stress_draws

        stress = stress_draws(ts.test, draws=a.stress_draws)  # transformations of the same test trials (same ids)
    sec = run_dataset("reaching", libs, ts.train, ts.test, out, stress, not a.quiet, leave_out=True)
    save_model_files(sec, out, "reaching")
    report["datasets"]["reaching"] = sec
    print(f"reaching done ({sec['seconds']:.0f} s); best mode {sec['best_mode']}")
    if not a.no_lasa:
        from dmp_recognition.datasets.lasa import load_lasa

        la = load_lasa()
        llib, _ = rp.load_or_train(models / "lasa_paper", la.train, progress=not a.quiet)
        llibs = {"": llib}
        if not a.no_finetuned:
            llibs[" +ft"], _ = rp.load_or_train(models / f"lasa_rollout{FINETUNE_EPOCHS}", la.train,
                                                progress=not a.quiet, rollout_epochs=FINETUNE_EPOCHS)
        lsec = run_dataset("lasa", llibs, la.train, la.test, out, None, not a.quiet, leave_out=False)
        save_model_files(lsec, out, "lasa")
        report["datasets"]["lasa"] = lsec
        print(f"LASA done ({lsec['seconds']:.0f} s); best mode {lsec['best_mode']}")
    report["seconds"] = time.perf_counter() - t0
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float), encoding="utf-8")
    (out / "report.md").write_text(markdown(report), encoding="utf-8")
    for name, sec in report["datasets"].items():
        for m in ("paper (Upsilon 1.9)", "paper", sec["best_mode"], "Gaussian prefix"):
            t = sec["methods"][m]["test"]
            print(f"{name:9s} {m:22s} A {100 * t['accuracy']:5.1f} %  E(all) {100 * t['earliness_all']:5.1f} %  "
                  f"HM {t['hm']:.3f}")
    print(f"report: {out / 'report.md'} ({report['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
