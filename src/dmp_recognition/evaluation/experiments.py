"""The experiments of the comparison (``python -m dmp_recognition.cli.compare``), one method each.

:class:`DatasetComparison` runs every mode and baseline on one data set, step by step: paper mode, the horizon
choice of the re-anchored and calibrated modes, the onset prior, integrator and shared-tempo variants, progress
bins, the tempo grid, the selection of the best mode (on validation only), the reject option, the baselines, the
rest check, the leave-one-behaviour-out runs, the stress variants and the figures. :func:`own_data_comparison`
measures chosen modes against the baselines on a lab's own trial folder with its own model. The protocol is in
:mod:`dmp_recognition.evaluation.comparison`; the report template in
:mod:`dmp_recognition.evaluation.comparison_report`.

Every recognizer is built by the one factory (:func:`dmp_recognition.recognition.factory.make_recognizer`) at
the data set's rate; episodes are trimmed with the speed threshold the library was trained with.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition.factory import make_recognizer
from dmp_recognition.recognition.recognizer import model_speed_threshold

HORIZONS = (3, 5, 10, 15)
FIT_HORIZON = 15  # frames: horizon of the long-horizon fit gate measured next to the reject option
PRIOR_WEIGHTS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0)  # onset-prior weights tried on the chosen re-anchored horizon
PRIOR_MIN_GAIN = 0.01  # validation HM the onset prior must add to be adopted
SHARED_TEMPOS = (0.75, 1.0, 1.33)  # tempo grid shared by every hypothesis (re-anchored variants)
INF = math.inf


def within_cost_target(method: str) -> bool:
    """False for the modes whose per-frame update exceeds the cost target (200 us for 6 hypotheses, 5 ms for
    1,000; measured by ``python bench/bench_modes_update.py --horizons 3 --clock cpu``): the 5-tempo grid of
    ``tempo`` and the shared 3-tempo grid with RK4 (``... tempo-shared``; with the midpoint integrator,
    ``... tempo-shared midpoint``, it is within). They are measured and reported, but not chosen."""
    return not (method.startswith("tempo") or method.endswith("tempo-shared"))


def _strip(params: dict) -> dict:
    return {k: v for k, v in params.items() if k in ("integrator", "tempos", "tempo_pooling")}


class DatasetComparison:
    """Every mode and baseline on one data set (see the module docstring).

    Parameters
    ----------
    name : str
        Data set name (figure file prefix).
    libs : dict
        Library tag -> fitted library: ``""`` the reproduction's (required; paper mode runs on it), ``" +ft"``
        the trajectory fine-tuned one (optional). Every mode runs on every library; the method name carries
        the tag. All must hold out the same validation demonstrations (stored by trial id).
    train, test : sequences of Trial
    out : Path
        Folder of the figures.
    rate_hz : float
        Frame rate of the trials, Hz.
    """

    def __init__(self, name: str, libs: dict, train, test, out: Path, rate_hz: float) -> None:
        self.name, self.libs, self.train, self.test, self.out = name, libs, list(train), list(test), Path(out)
        self.rate = float(rate_hz)
        self.lib = libs[""]
        self.speed = model_speed_threshold(self.lib)
        self.fit_trials, self.val = cmp.validation_split(self.lib, self.train)
        val_ids = {t.trial_id for t in self.val}
        for tag, lb in libs.items():  # same held-out demonstrations, or the protocol would leak
            if {t.trial_id for t in cmp.validation_split(lb, self.train)[1]} != val_ids:
                raise cmp.SplitError(
                    f"library {tag!r} holds out other validation demonstrations than the paper library"
                )
        self.sec: dict = {
            "train": len(self.train),
            "validation": len(self.val),
            "test": len(self.test),
            "rate_hz": self.rate,
            "speed_threshold": self.speed,
            "methods": {},
            "horizon": {},
            "progress_bins": {},
            "libraries": {tag or "regression": lb.metadata()["hyperparameters"] for tag, lb in libs.items()},
        }
        self.records: dict = {}  # method -> (validation records, test records)
        self.facs: dict = {}  # method -> (library, factory of recognizers with threshold inf)
        self.best: dict = {}  # mode kind + tag -> (result, val records, test records, factory, extra)
        self.noises: dict = {}
        self.runs: dict = {}  # baseline name -> baseline fitted on every training trial

    # ------------------------------------------------------------------ helpers
    def make(self, lb, mode: str, **params):
        """A recognizer of ``mode`` on ``lb`` at the data set's rate, threshold inf unless given."""
        params.setdefault("threshold", INF)
        return make_recognizer(lb, mode, rate_hz=self.rate, **params)

    def mode_run(self, lb, factory, scale: float = 1.0) -> tuple[list, list]:
        """(validation, test) records of ``factory(lb)``, scores times ``scale``."""
        rv = cmp.scaled(cmp.mode_records(factory(lb), self.val), scale)
        rt = cmp.scaled(cmp.mode_records(factory(lb), self.test), scale)
        return rv, rt

    def add(self, method: str, rv, rt, factory=None, lb=None, **kw) -> dict:
        """Record a method's result (operating point on validation) and its records."""
        res = cmp.method_result(method, rv, rt, **kw)
        self.sec["methods"][method] = res
        self.records[method] = (rv, rt)
        if factory is not None:
            self.facs[method] = (lb, factory)
        return res

    def noise_for(self, lb, H: int, bins: int = 1, trials=None):
        """Residual noise model of ``lb`` at horizon ``H`` fitted on ``trials`` (default: validation)."""
        from dmp_recognition.recognition.likelihood import ResidualNoiseModel, collect_residuals, episode_from_trial
        from dmp_recognition.recognition.reanchored import ReanchoredRollout

        window = self.make(lb, "paper").velocity_window
        eps = [
            episode_from_trial(t, self.speed, velocity_window=window) for t in (self.val if trials is None else trials)
        ]
        res = collect_residuals(
            lb, eps, lambda: ReanchoredRollout(horizon=H, dt=1.0 / self.rate), velocity_window=window
        )
        return ResidualNoiseModel.fit(
            res,
            dim=lb.dim_,
            progress_bins=bins,
            max_lead=H,
            policy={"name": "reanchored", "horizon": H, "leads": "all", "rate_hz": self.rate},
        )

    def calibration(self, lb, H: int, bins: int = 1, tempos=(1.0,)):
        """(noise model with its temperature, scaled validation records, test records, factory)."""
        from dmp_recognition.recognition.likelihood import fit_temperature

        nm = self.noise_for(lb, H, bins)

        def fac(lb2):
            return self.make(
                lb2,
                "tempo" if len(tempos) > 1 else "calibrated",
                calibration=nm,
                **({"tempos": tempos} if len(tempos) > 1 else {}),
            )

        rv = cmp.mode_records(fac(lb), self.val)
        T = fit_temperature([r.errors for r in rv], [r.labels.index(tuple(r.true_label)) for r in rv])
        nm.temperature = T  # from here on fac(...) recognizers score at temperature T (online = offline)
        nm.report = {"fitted_on": f"{len(self.val)} held-out training demonstrations", "temperature": T}
        rt = cmp.mode_records(fac(lb), self.test)
        return nm, cmp.scaled(rv, T), rt, fac

    # ------------------------------------------------------------------ steps
    def paper(self) -> None:
        """Paper mode at the paper's 1.9 and at its own validation optimum (reproduction library)."""

        def fac(lb):
            return self.make(lb, "paper")

        pv, pt = self.mode_run(self.lib, fac)
        self.sec["methods"]["paper (Upsilon 1.9)"] = cmp.method_result("paper (Upsilon 1.9)", pv, pt, threshold=1.9)
        self.add("paper", pv, pt, fac, self.lib)
        self.paper_factory = fac
        from dmp_recognition.recognition.onset_prior import OnsetPrior

        # the gradient-training demonstrations only
        self.prior = OnsetPrior.fit(self.fit_trials, behaviours=self.lib.behaviours_, speed_threshold=self.speed)
        self.sec["onset_prior"] = {"model": self.prior.to_dict(), "libraries": {}}

    def horizons(self, tag: str, lb, kind: str) -> None:
        """``kind`` ("reanchored" | "calibrated") at every horizon; the one with the best validation HM is kept."""
        rows = []
        for H in HORIZONS:
            if kind == "reanchored":

                def fac(lb2, H=H):
                    return self.make(lb2, "reanchored", horizon=H)

                rv, rt = self.mode_run(lb, fac)
                extra = {}
            else:
                nm, rv, rt, fac = self.calibration(lb, H)
                extra = {"noise": nm}
            res = cmp.method_result(f"{kind}{tag} H={H}", rv, rt, params={"horizon": H})
            rows.append((res, rv, rt, fac, extra))
        self.sec["horizon"][kind + tag] = [
            {
                "horizon": r[0]["params"]["horizon"],
                "validation_hm": r[0]["validation"]["hm"],
                "threshold": r[0]["threshold"],
                "test": r[0]["test"],
                "oracle_hm": r[0]["oracle"]["hm"],
            }
            for r in rows
        ]
        chosen = max(rows, key=lambda r: r[0]["validation"]["hm"])
        chosen[0]["name"] = kind + tag
        self.sec["methods"][kind + tag] = chosen[0]
        self.records[kind + tag] = (chosen[1], chosen[2])
        self.best[kind + tag] = chosen
        self.facs[kind + tag] = (lb, chosen[3])

    def onset_prior(self, tag: str, lb) -> None:
        """Onset-prior weights tried offline on validation on the chosen re-anchored configuration (exactly the
        online scores, :func:`~dmp_recognition.evaluation.comparison.with_onset_prior`); adopted only if the
        validation HM gains :data:`PRIOR_MIN_GAIN`."""
        ra = "reanchored" + tag
        H_ra = self.best[ra][0]["params"]["horizon"]
        rv0 = self.records[ra][0]
        rows = [{"weight": 0.0, "validation_hm": self.sec["methods"][ra]["validation"]["hm"]}]
        for w in PRIOR_WEIGHTS:
            rows.append(
                {
                    "weight": w,
                    "validation_hm": cmp.choose_threshold(cmp.with_onset_prior(rv0, self.val, self.prior, w))["hm"],
                }
            )
        top = max(rows, key=lambda r: r["validation_hm"])
        adopted = top["validation_hm"] >= rows[0]["validation_hm"] + PRIOR_MIN_GAIN
        self.sec["onset_prior"]["libraries"][ra] = {
            "horizon": H_ra,
            "weights": rows,
            "adopted": adopted,
            "weight": top["weight"] if adopted else 0.0,
        }
        if adopted:

            def fac_p(lb2, H=H_ra, w=top["weight"]):
                return self.make(lb2, "reanchored", horizon=H, onset_prior=self.prior, onset_prior_weight=w)

            rvp, rtp = self.mode_run(lb, fac_p)
            res = self.add(
                f"{ra} +prior", rvp, rtp, fac_p, lb, params={"horizon": H_ra, "onset_prior_weight": top["weight"]}
            )
            self.best[f"{ra} +prior"] = (res, rvp, rtp, fac_p, {})

    def variants(self, tag: str, lb) -> None:
        """Integrator and one tempo for the observed person (a tempo grid shared by every hypothesis) on the chosen
        re-anchored horizon; variants over the per-frame cost target are measured but never chosen."""
        ra = "reanchored" + tag
        H_ra = self.best[ra][0]["params"]["horizon"]
        for integrator, tempos in (("midpoint", (1.0,)), ("rk4", SHARED_TEMPOS), ("midpoint", SHARED_TEMPOS)):
            vname = (
                ra + (" tempo-shared" if len(tempos) > 1 else "") + (" midpoint" if integrator == "midpoint" else "")
            )

            def fac_v(lb2, H=H_ra, integrator=integrator, tempos=tempos):
                return self.make(
                    lb2, "reanchored", horizon=H, integrator=integrator, tempos=tempos, tempo_pooling="shared"
                )

            rvv, rtv = self.mode_run(lb, fac_v)
            self.add(
                vname,
                rvv,
                rtv,
                fac_v,
                lb,
                params={
                    "horizon": H_ra,
                    "integrator": integrator,
                    **({"tempos": list(tempos), "tempo_pooling": "shared"} if len(tempos) > 1 else {}),
                },
            )

    def progress_bins(self, tag: str, lb) -> None:
        """Three progress bins of the noise model (calibrated, chosen horizon), kept only if validation HM gains."""
        cal = "calibrated" + tag
        H_cal = self.best[cal][0]["params"]["horizon"]
        nm3, rv3, rt3, fac3 = self.calibration(lb, H_cal, bins=3)
        res3 = cmp.method_result(f"{cal} (3 progress bins)", rv3, rt3, params={"horizon": H_cal, "progress_bins": 3})
        one = self.sec["methods"][cal]["validation"]["hm"]
        self.sec["progress_bins"][cal] = {"1": one, "3": res3["validation"]["hm"], "test_hm_3": res3["test"]["hm"]}
        if res3["validation"]["hm"] > one:
            res3["name"] = cal
            self.sec["methods"][cal] = res3
            self.records[cal] = (rv3, rt3)
            self.best[cal] = (res3, rv3, rt3, fac3, {"noise": nm3})
            self.facs[cal] = (lb, fac3)
        self.noises[tag] = self.best[cal][4]["noise"]

    def tempo_grid(self, tag: str, lb) -> None:
        """The 5-tempo grid on the calibrated configuration."""
        from dmp_recognition.recognition.tempo import DEFAULT_TEMPOS

        H_cal = self.best["calibrated" + tag][0]["params"]["horizon"]
        nmt, rvt, rtt, fact = self.calibration(lb, H_cal, bins=self.noises[tag].progress_bins, tempos=DEFAULT_TEMPOS)
        res = self.add("tempo" + tag, rvt, rtt, fact, lb, params={"horizon": H_cal, "tempos": list(DEFAULT_TEMPOS)})
        self.best["tempo" + tag] = (res, rvt, rtt, fact, {"noise": nmt})

    def library_modes(self, tag: str, lb) -> None:
        """Every mode on one library."""
        if tag:  # paper mode on the fine-tuned library, for reference
            pv, pt = self.mode_run(lb, self.paper_factory)
            self.add(f"paper{tag}", pv, pt)
        for kind in ("reanchored", "calibrated"):
            self.horizons(tag, lb, kind)
        self.onset_prior(tag, lb)
        self.variants(tag, lb)
        self.progress_bins(tag, lb)
        self.tempo_grid(tag, lb)

    def select(self, stress: bool) -> None:
        """The best mode (every mode on every library within the cost target) by validation HM; with stress
        variants, by the validation HM averaged over the clean validation trials and their four stress variants
        (the same transformations, one draw, at the clean operating point)."""
        mode_rows = [
            m
            for m in self.sec["methods"]
            if within_cost_target(m) and m.split(" ")[0].split("+")[0] in ("reanchored", "calibrated", "tempo")
        ]
        clean = {m: self.sec["methods"][m]["validation"]["hm"] for m in mode_rows}
        score = dict(clean)
        if stress:
            from dmp_recognition.evaluation.stress import stress_variants

            val_stress = stress_variants(self.val)
            sel = {}
            for m in mode_rows:
                lb_m, fac_m = self.facs[m]
                th = self.sec["methods"][m]["threshold"]
                hms = {
                    v: cmp.summarise(cmp.mode_records(fac_m(lb_m), trials, onset_delay=delay), th)["hm"]
                    for v, (trials, delay) in val_stress.items()
                }
                hms = {k: (0.0 if not math.isfinite(x) else x) for k, x in hms.items()}
                score[m] = (clean[m] + sum(hms.values())) / (1 + len(hms))
                sel[m] = {"clean": clean[m], **hms, "mean": score[m]}
            self.sec["selection"] = {
                "rule": "validation HM averaged over the clean validation trials and their stress variants",
                "modes": sel,
            }
        else:
            self.sec["selection"] = {
                "rule": "validation HM",
                "modes": {m: {"clean": score[m], "mean": score[m]} for m in mode_rows},
            }
        self.sec["cost_excluded"] = [m for m in self.sec["methods"] if not within_cost_target(m)]
        self.best_mode = max(mode_rows, key=lambda m: score[m])
        best_lib = self.facs[self.best_mode][0]
        self.best_lib = best_lib
        self.best_tag = next(tag for tag, lb in self.libs.items() if lb is best_lib)
        bp = self.sec["methods"][self.best_mode]["params"]
        self.H_best = bp["horizon"]
        self.euclid = self.best_mode.startswith("reanchored")
        self.w_best = bp.get("onset_prior_weight", 0.0)
        self.best_dyn = {
            "integrator": bp.get("integrator", "rk4"),
            "tempos": tuple(bp.get("tempos", (1.0,))),
            "tempo_pooling": bp.get("tempo_pooling", "hypothesis"),
        }

    def reject_factory(self, nm, rest=None, horizon: int | None = None, score_horizon: int | None = None):
        """Factory of the reject mode on the best mode's configuration (the fit statistic of ``nm``; with a
        Euclidean best mode the noise model only gives the fit, the scores stay Euclidean)."""

        def fac(lb2):
            return self.make(
                lb2,
                "reject",
                calibration=nm,
                reject_threshold=INF,
                horizon=horizon or self.H_best,
                score_horizon=score_horizon,
                score="euclidean" if self.euclid else "nll",
                onset_prior=self.prior if self.w_best else None,
                onset_prior_weight=self.w_best,
                rest_check=rest,
                **self.best_dyn,
            )

        return fac

    def reject(self) -> None:
        """The reject option on the best mode, threshold from the validation records."""
        if self.euclid:
            self.nm_rej = self.noise_for(self.best_lib, self.H_best)
            fac = self.reject_factory(self.nm_rej)
            rej_v, rej_t = (
                cmp.mode_records(fac(self.best_lib), self.val),
                cmp.mode_records(fac(self.best_lib), self.test),
            )
        else:
            self.nm_rej = self.best[self.best_mode][4]["noise"]
            rej_v, rej_t = self.records[self.best_mode]
        c = cmp.reject_threshold_from(rej_v)
        bp = self.sec["methods"][self.best_mode]["params"]
        self.add(
            "reject",
            cmp.with_reject(rej_v, c),
            cmp.with_reject(rej_t, c),
            params={
                "on": self.best_mode,
                "reject_threshold": c,
                "horizon": self.H_best,
                "score": "euclidean" if self.euclid else "nll",
                **({"onset_prior_weight": self.w_best} if self.w_best else {}),
                **_strip(bp),
            },
        )
        self.nm_rej.report["reject_threshold"] = c
        self.reject_c = c

    def baselines(self) -> None:
        """1-NN DTW, k-NN and the Gaussian prefix: fitted on the fit trials for validation, on every training
        trial for the test."""
        from dmp_recognition.baselines import DTWNearestNeighbour, EuclideanKNN, GaussianPrefix

        for cls in (DTWNearestNeighbour, EuclideanKNN, GaussianPrefix):
            bv = cls(speed_threshold=self.speed).fit(self.fit_trials).records(self.val)
            full = cls(speed_threshold=self.speed).fit(self.train)
            self.add(cls.name, bv, full.records(self.test))
            self.runs[cls.name] = full

    def rest_check(self) -> None:
        """Rest check with every behaviour known (rest points from the gradient-training demonstrations,
        threshold from the held-out ones): how many known test motions it would wrongly reject at their end."""
        from dmp_recognition.recognition.rest_check import RestCheck

        rest = RestCheck.fit(self.fit_trials, behaviours=self.lib.behaviours_, speed_threshold=self.speed)
        rest.calibrate(self.val)
        stats = [rest.statistic(t) for t in self.test]
        self.sec["rest_check"] = {
            "model": rest.to_dict(),
            "threshold_m": rest.threshold,
            "test_ended_rejected": sum(x > rest.threshold for x in stats) / len(stats),
            "test_max_m": float(max(stats)),
        }
        self.rest = rest

    def leave_one_out(self) -> None:
        """Each behaviour left out of the library: the reject option and the rest check must reject (or decide
        late) its trials while the known ones pass."""
        self.sec["leave_one_out"] = [self._leave_out(b) for b in self.lib.behaviours_]

    def _leave_out(self, b: str) -> dict:
        from dmp_recognition.recognition.rest_check import RestCheck

        known_b = [x for x in self.best_lib.behaviours_ if x != b]
        sub = cmp.library_subset(self.best_lib, known_b)
        known_val = [t for t in self.val if t.behaviour != b]
        nm_sub = self.noise_for(sub, self.H_best, trials=known_val) if self.euclid else self.nm_rej
        rc = RestCheck.fit(
            [t for t in self.fit_trials if t.behaviour != b], behaviours=known_b, speed_threshold=self.speed
        )
        rc.calibrate(known_val)
        fac = self.reject_factory(nm_sub, rc)
        cb = cmp.reject_threshold_from(cmp.mode_records(fac(sub), known_val))
        rt = cmp.with_rest_check(cmp.mode_records(fac(sub), self.test), rc.threshold)
        th = self.sec["methods"][self.best_mode]["threshold"]
        unknown = [r for r in rt if r.true_label[0] == b]
        known = [r for r in rt if r.true_label[0] != b]
        paper_sub = cmp.library_subset(self.lib, [x for x in self.lib.behaviours_ if x != b])
        pv_sub = cmp.mode_records(self.make(paper_sub, "paper"), [t for t in self.test if t.behaviour == b])
        row = {"left_out": b, "reject_threshold": cb, "rest_threshold": rc.threshold}
        if FIT_HORIZON > self.H_best:
            row["long_fit"] = self._long_fit(b, sub, known_val, nm_sub, th)
        row.update(
            {
                "known_ended_rejected": sum(r.ended_rejected() for r in known) / len(known),
                "known_flagged": cmp.reject_outcome(cmp.with_reject(known, cb), th)["flagged"],
                "unknown_with_reject": cmp.reject_outcome(cmp.with_reject(unknown, cb), th),
                "unknown_without_reject": cmp.reject_outcome(unknown, th),
                "unknown_paper_mode": cmp.reject_outcome(pv_sub, 1.9),
                "known_with_reject": cmp._slim(cmp.summarise(cmp.with_reject(known, cb), th)),
                "known_without_reject": cmp._slim(cmp.summarise(known, th)),
            }
        )
        return row

    def _long_fit(self, b: str, sub, known_val, nm_sub, th: float) -> dict:
        """Long-horizon fit gate: decide with the best mode's scores, gate with the fit of leads 1..15."""
        nm_long = self.noise_for(sub, FIT_HORIZON, trials=known_val)
        nm_long.temperature = nm_sub.temperature
        fac = self.reject_factory(nm_long, horizon=FIT_HORIZON, score_horizon=self.H_best)
        rv_l = cmp.mode_records(fac(sub), known_val)
        rt_l = cmp.mode_records(fac(sub), self.test)
        cl = cmp.reject_threshold_from(rv_l)
        unknown = cmp.with_reject([r for r in rt_l if r.true_label[0] == b], cl)
        known = cmp.with_reject([r for r in rt_l if r.true_label[0] != b], cl)
        return {
            "fit_horizon": FIT_HORIZON,
            "reject_threshold": cl,
            "unknown": cmp.reject_outcome(unknown, th),
            "known": cmp._slim(cmp.summarise(known, th)),
            "known_flagged": cmp.reject_outcome(known, th)["flagged"],
        }

    def stress(self, stress_sets: dict) -> None:
        """Stress variants of the test trials at the unchanged operating points."""
        self.sec["stress"] = {}
        for sname, draws in stress_sets.items():
            row: dict = {}
            for m, (lb, fac) in self.facs.items():
                rts = [cmp.mode_records(fac(lb), trials, onset_delay=delay) for trials, delay in draws]
                self._put(row, m, self.records[m][1], rts, self.sec["methods"][m]["threshold"])
                if m == "paper":
                    self._put(row, "paper (Upsilon 1.9)", self.records[m][1], rts, 1.9)
            fac = self.reject_factory(self.nm_rej)
            rts = [
                cmp.with_reject(cmp.mode_records(fac(self.best_lib), trials, onset_delay=delay), self.reject_c)
                for trials, delay in draws
            ]
            self._put(row, "reject", self.records["reject"][1], rts, self.sec["methods"]["reject"]["threshold"])
            for bname, run in self.runs.items():
                self._put(
                    row,
                    bname,
                    self.records[bname][1],
                    [run.records(trials, delay) for trials, delay in draws],
                    self.sec["methods"][bname]["threshold"],
                )
            self.sec["stress"][sname] = row

    @staticmethod
    def _put(row: dict, label: str, clean_records, stressed_draws, th: float) -> None:
        sums = [cmp.summarise(d, th) for d in stressed_draws]
        row[label] = {k: float(np.mean([x[k] for x in sums])) for k in ("accuracy", "earliness_all", "hm")}
        row[label]["paired"] = cmp.paired_change_draws(clean_records, stressed_draws, th)

    def figures(self) -> None:
        """Forced accuracy, trade-off, horizon and reliability figures into ``out``."""
        from dmp_recognition.evaluation import figures

        sec, name, prefix = self.sec, self.name, f"{self.name}_"
        cal_best = "calibrated" + self.best_tag
        sec["reliability"] = {
            "calibrated": cmp.reliability(self.records[cal_best][1]),
            "paper": cmp.reliability(self.records["paper"][1]),
        }
        methods = {m: r for m, r in sec["methods"].items() if m != "paper (Upsilon 1.9)"}
        files = {
            "forced": figures.forced_accuracy_figure(
                {m: r["forced"] for m, r in methods.items()},
                self.out / f"{prefix}forced_accuracy.png",
                title=f"{name}: accuracy forced at a fraction of the motion",
            ),
            "tradeoff": figures.tradeoff_figure(
                {m: r["test_sweep"] for m, r in methods.items()},
                self.out / f"{prefix}tradeoff.png",
                title=f"{name}: accuracy vs earliness along each threshold sweep (test)",
            ),
            "horizon": figures.horizon_figure(sec["horizon"], self.out / f"{prefix}horizon.png", name),
            "reliability": figures.reliability_figure(sec["reliability"], self.out / f"{prefix}reliability.png", name),
        }
        sec["files"] = {k: v.name for k, v in files.items()}

    # ------------------------------------------------------------------ all
    def run(self, stress_sets: dict | None, leave_out: bool) -> dict:
        """Every step; returns the JSON-able section (model objects under ``noise``, ``reject_noise``, ``prior``,
        ``rest``: :func:`save_model_files` writes and removes them)."""
        t_start = time.perf_counter()
        self.paper()
        for tag, lb in self.libs.items():
            self.library_modes(tag, lb)
        self.select(bool(stress_sets))
        self.reject()
        self.baselines()
        self.sec["best_mode"] = self.best_mode
        noise = self.noises[self.best_tag]
        self.sec["noise_model"] = noise.to_dict()
        self.rest_check()
        if leave_out:
            self.leave_one_out()
        if stress_sets:
            self.stress(stress_sets)
        self.figures()
        self.sec.update(
            {
                "noise": noise,
                "reject_noise": self.nm_rej,
                "prior": self.prior,
                "rest": self.rest,
                "best_library": self.best_tag.strip() or "regression",
                "seconds": time.perf_counter() - t_start,
            }
        )
        return self.sec


MODEL_FILES = {
    "noise": "calibration",
    "reject_noise": "reject_calibration",
    "prior": "onset_prior",
    "rest": "rest_check",
}  # section key -> file stem: the JSON model files a data set's run writes


def save_model_files(sec: dict, out: Path, name: str) -> None:
    """Move the fitted noise models, onset prior and rest check out of ``sec`` into ``out/<stem>_<name>.json``."""
    for key, stem in MODEL_FILES.items():
        sec.pop(key).save(Path(out) / f"{stem}_{name}.json")


def own_data_comparison(
    library, train, test, modes: dict, rate_hz: float, out: Path, name: str, progress: bool = False
) -> dict:
    """Chosen modes of one library against the baselines on a lab's own trials.

    Parameters
    ----------
    library : BehaviourLibrary
        Trained on ``train`` (its validation split, stored by trial id, chooses every operating point).
    train, test : sequences of Trial
    modes : dict
        Method name -> (mode, parameters) or (mode, parameters, library) for the factory (default library:
        ``library``, whose stored validation split every library must share); a ``threshold`` parameter is used
        as given (not chosen on validation).
    rate_hz : float
        Frame rate of the trials, Hz.
    out : Path
        Folder of the figures.
    name : str
        Data set name.

    Returns
    -------
    dict
        The JSON-able section (methods with validation and test summaries, forced accuracy, figures).
    """
    from dmp_recognition.baselines import DTWNearestNeighbour, EuclideanKNN, GaussianPrefix
    from dmp_recognition.evaluation import figures
    from dmp_recognition.recognition.fusion import validation_parameters

    t_start = time.perf_counter()
    speed = model_speed_threshold(library)
    fit_trials, val = cmp.validation_split(library, train)
    sec: dict = {
        "name": name,
        "train": len(train),
        "validation": len(val),
        "test": len(test),
        "rate_hz": rate_hz,
        "speed_threshold": speed,
        "methods": {},
    }
    for method, (mode, params, *lib) in modes.items():
        params = dict(params)
        fixed = params.pop("threshold", None)
        mlib = lib[0] if lib else library
        rec = make_recognizer(mlib, mode, rate_hz=rate_hz, threshold=INF, **params)
        vparams = validation_parameters(params, mlib, fit_trials, rate_hz, speed)  # templates: never a trial itself
        vrec = rec if vparams is params else make_recognizer(mlib, mode, rate_hz=rate_hz, threshold=INF, **vparams)
        rv = cmp.mode_records(vrec, val, progress=progress, desc=f"{method} (validation)")
        rt = cmp.mode_records(rec, test, progress=progress, desc=f"{method} (test)")
        sec["methods"][method] = cmp.method_result(method, rv, rt, threshold=fixed, params={"mode": mode, **params})
    for cls in (DTWNearestNeighbour, EuclideanKNN, GaussianPrefix):
        bv = cls(speed_threshold=speed).fit(fit_trials).records(val)
        bt = cls(speed_threshold=speed).fit(train).records(test)
        sec["methods"][cls.name] = cmp.method_result(cls.name, bv, bt)
    path = figures.forced_accuracy_figure(
        {m: r["forced"] for m, r in sec["methods"].items()},
        Path(out) / "own_forced_accuracy.png",
        title=f"{name}: accuracy forced at a fraction of the motion",
    )
    sec["files"] = {"forced": path.name}
    sec["seconds"] = time.perf_counter() - t_start
    return sec
