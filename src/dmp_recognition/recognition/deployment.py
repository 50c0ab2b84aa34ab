"""A deployed recognizer: one model folder holding everything a configuration needs, chosen on validation data.

:func:`train_deployment` turns labelled training trials into a *deployed model folder* (what
``python -m dmp_recognition.cli.train`` writes)::

    MODEL/
      deployment.json          what is in the folder and the configuration to run (checked on load, no pickle)
      metadata.json, weights.pt  the behaviour library, regression-trained (the paper's training; paper mode)
      finetuned/               the same library after trajectory fine-tuning (when the chosen configuration uses it)
      multistep/               the fine-tuned library after multi-step training (dmp.multistep; when chosen)
                               (with ``DeploySettings.ensemble`` K > 1 both are the mean of K members trained from
                               K initialisations: :mod:`dmp_recognition.dmp.ensemble`)
      calibration.json         residual noise model (when the chosen mode is calibrated)
      onset_prior.json         onset prior (when it helps on validation)
      rest_check.json          rest check (when it helps: see below)
      prefix_templates.json    object-centred demonstrations of every training trial (when the mode is fused)
      reject_curve.json        the during-motion reject statistic's validation curve and threshold (mode fused)

Every choice is made on the *validation split*: the demonstrations the library held out from gradient training
(its early-stopping split, stored by trial id in the model and in ``deployment.json``); no other trial is used:

1. the default configuration — :data:`DEFAULT_CANDIDATE` (mode ``fused``) on the fine-tuned and the multi-step
   library, the better of the two kept (the regression library when there is neither) — or, with
   ``selection="all"``, every candidate of
   :data:`CANDIDATES` (modes within the per-frame cost of the recommended configuration) on both libraries, runs
   over the validation trials and their four stress variants (the same
   trials faster or slower, with more marker noise, with dropout bursts, with a late onset:
   :func:`dmp_recognition.evaluation.stress.stress_variants`); its threshold is the one whose HM averaged over
   the five sets is highest. The clean validation trials alone put the threshold where they are easy: the
   libraries were early-stopped on them, so held-out motions look better there than new ones (on the generated
   reaching set the clean optimum lost 3 points of test HM). The noise model of a calibrated candidate and its
   temperature are fitted on the clean validation trials (the protocol of the comparison). The fused candidate
   (re-anchored score + prefix weight x nearest-demonstration prefix score, :mod:`~dmp_recognition.recognition.
   fusion`) scores the validation trials against templates of the gradient-training demonstrations only (a
   validation trial never meets itself); its prefix weight is :func:`~dmp_recognition.recognition.fusion.
   likelihood_weight` on the clean validation trials, its threshold the same stress-averaged optimum. The
   deployed templates are fitted on every training trial;
2. the candidate with the highest such HM is kept (ties: the earlier, cheaper one). The mode is fixed by default
   because a choice among 18 candidates on a few dozen validation trials is noise-driven: on the second reaching
   generator (seed 2011) it picked paper mode, test HM 0.565 against 0.583 for k-NN, where the default reaches a
   higher HM than every baseline (``docs/deploy.md``). ``selection="all"`` still reports every candidate;
3. the onset prior (fitted on the gradient-training demonstrations) is tried at :data:`PRIOR_WEIGHTS` on it and
   kept when that HM gains at least :data:`PRIOR_MIN_GAIN` (measured online, as deployed);
4. the rest check (rest points from the gradient-training demonstrations, threshold from the validation ones)
   is kept when it can tell an unknown action from a known one on this data: with each behaviour left out in
   turn it must catch at least :data:`REST_MIN_CAUGHT` of that behaviour's validation trials on average, and,
   each validation trial left out in turn from the threshold, wrongly reject at most :data:`REST_MAX_FALSE` of
   the known ones. (It can only lose known decisions, so it is not judged by HM; where every behaviour ends at
   the same place relative to its object it catches nothing and is left out.)
5. with the fused mode, the reject statistic of mode ``fused_reject``
   (:mod:`~dmp_recognition.recognition.cumulative_reject`) is calibrated on the clean validation trials of the
   chosen configuration: its curve, its reject threshold (1.25 x the 95 % quantile of the trials' largest ratio)
   and a hold at that quantile (no decision while the ratio is above it). It is not part of the deployed
   configuration, which reacts earlier, but a second one, ``reject`` in ``deployment.json``: the same
   configuration in mode ``fused_reject``, one parameter away (``mode="fused_reject"``).

:func:`deploy_libraries` runs steps 1-5 and writes the folder for libraries trained elsewhere (another recipe, an
ensemble of your own).

:class:`Deployment` reads such a folder back (every part checked: the JSON against its schema, the libraries and
model files by their own loaders, the validation split against the libraries) and gives the recognizer
configuration: :meth:`Deployment.configuration` (library, mode, factory parameters) and
:meth:`Deployment.node_parameters` (the same as ROS parameters: library folder, ``~mode``, ``~upsilon``,
``~mode_params`` with file paths). :func:`dmp_recognition.recognition.factory.from_model_folder` builds the
recognizer. Paper mode stays one parameter away: ``mode="paper"`` runs on the regression-trained library at the
paper's threshold; so does the during-motion reject (``mode="fused_reject"``, when the folder has it).
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, StringConstraints

from dmp_recognition import schema
from dmp_recognition.dmp.library import ModelFormatError

DEPLOYMENT_FILE = "deployment.json"
DEPLOYMENT_FORMAT = "dmp_recognition.deployment"
DEPLOYMENT_VERSION = 1
FINETUNED_FOLDER = "finetuned"
MULTISTEP_FOLDER = "multistep"
LIBRARY_FOLDERS = {"regression": ".", "finetuned": FINETUNED_FOLDER, "multistep": MULTISTEP_FOLDER}
PART_FILES = {
    "calibration": "calibration.json",
    "onset_prior": "onset_prior.json",
    "rest_check": "rest_check.json",
    "templates": "prefix_templates.json",
    "reject_curve": "reject_curve.json",
}
LIBRARIES = ("regression", "finetuned", "multistep")
LibraryRole = Literal["regression", "finetuned", "multistep"]
DEPLOYED = "deployed"  # the mode name that means "the folder's configuration" (CLIs: --mode deployed)

#: trajectory fine-tuning epochs of the second library (the comparison's "+ft" library has 200): with the multi-step
#: training after it, 50 gave the deployed default the same test HM within 0.005 on the five transfer sets at
#: about half the training time (docs/comparison/transfer.md, ideas table)
DEFAULT_FINETUNE_EPOCHS = 50
DEFAULT_MULTISTEP_EPOCHS = 400  # multi-step fine-tuning of the third (dmp.multistep; early stopping ends it sooner)
PRIOR_WEIGHTS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0)  # onset-prior weights tried (as in the comparison)
PRIOR_MIN_GAIN = 0.01  # validation HM the onset prior must add to be kept
REST_MIN_CAUGHT = 0.5  # the rest check must catch this share of a left-out behaviour's validation trials ...
REST_MAX_FALSE = 0.1  # ... while wrongly rejecting at most this share of known ones
SHARED_TEMPOS = (0.75, 1.0, 1.33)
#: torch threads while training: the forcing networks are small, so on 2 cores one thread costs a quarter of the
#: CPU time of two (regression, 300 epochs on the 180 reaching demonstrations: 2.7 s vs 11.9 s of CPU)
TRAIN_THREADS = 1
SCORE = "hm_stressed_mean"  # what every choice maximises (see SELECTION_RULE)
SELECTION_RULE = (
    "validation HM averaged over the clean validation trials and their four stress variants "
    "(speed, marker noise, dropout bursts, onset delay; dmp_recognition.evaluation.stress)"
)

#: candidate configurations (name, mode, parameters), cheapest first. Each costs at most about what the
#: recommended configuration costs per frame (midpoint steps x tempos x horizon <= 20 network evaluations per
#: hypothesis and frame; ``python bench/bench_modes_update.py --horizons 3 5 10 --only midpoint --clock cpu``);
#: the fused candidate adds the prefix sums (one squared distance per template, tempo and hypothesis and frame;
#: ``python bench/bench_modes_update.py --horizons 3 --only fused --clock cpu``).
#: the configuration ``train`` deploys by default (``selection="default"``): its prefix weight and threshold are
#: chosen on the validation split; the mode itself was chosen across data sets (docs/comparison/transfer.md)
DEFAULT_CANDIDATE = "fused H=3 midpoint tempo-shared"
SELECTIONS = ("default", "all")
CANDIDATES: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("paper", "paper", {}),
    ("reanchored H=3 midpoint", "reanchored", {"horizon": 3, "integrator": "midpoint"}),
    ("reanchored H=5 midpoint", "reanchored", {"horizon": 5, "integrator": "midpoint"}),
    ("reanchored H=10 midpoint", "reanchored", {"horizon": 10, "integrator": "midpoint"}),
    (
        "reanchored H=3 midpoint tempo-shared",
        "reanchored",
        {"horizon": 3, "integrator": "midpoint", "tempos": SHARED_TEMPOS, "tempo_pooling": "shared"},
    ),
    ("calibrated H=3 midpoint", "calibrated", {"horizon": 3, "integrator": "midpoint"}),
    ("calibrated H=5 midpoint", "calibrated", {"horizon": 5, "integrator": "midpoint"}),
    ("calibrated H=10 midpoint", "calibrated", {"horizon": 10, "integrator": "midpoint"}),
    (
        "fused H=3 midpoint tempo-shared",
        "fused",
        {"horizon": 3, "integrator": "midpoint", "tempos": SHARED_TEMPOS, "tempo_pooling": "shared"},
    ),
)


class DeploymentError(ModelFormatError):
    """A deployed model folder is missing a part, is corrupt, or its configuration cannot be used (one line)."""


# ---------------------------------------------------------------------------------------------------------------
# deployment.json: the schema
RelativeName = Annotated[str, StringConstraints(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9_.\-/]+$")]
Label = Annotated[str, StringConstraints(min_length=1)]
Positive = Annotated[float, Field(gt=0, le=1e6)]


@schema.section
@dataclass
class DataInfo:
    """The training data: its name (from the manifest), where it came from, rate (Hz), units, speed threshold
    (m/s) the libraries were trained with, number of training trials and the behaviours."""

    name: Label
    rate_hz: Annotated[float, Field(gt=0, le=1e5)]
    units: Literal["m"]
    train_trials: Annotated[int, Field(ge=1)]
    behaviours: Annotated[list[Label], Field(min_length=1)]
    source: str = ""
    speed_threshold: Positive | None = None


@schema.section
@dataclass
class Configuration:
    """A recognizer configuration: which library, mode, threshold, factory parameters and the folder's model
    files it passes to the factory (parameter name -> file name in the folder)."""

    library: LibraryRole
    mode: Label
    threshold: Annotated[float, Field(ge=1, le=1e6)]
    params: dict[str, Any] = field(default_factory=dict)
    files: dict[Literal["calibration", "onset_prior", "rest_check", "templates", "reject_curve"], RelativeName] = field(
        default_factory=dict
    )


@schema.section
@dataclass
class DeploymentSpec:
    """What ``deployment.json`` must hold (every key typed and ranged; unknown keys are errors)."""

    format: str
    version: int
    data: DataInfo
    validation_ids: Annotated[list[Label], Field(min_length=1)]
    libraries: dict[LibraryRole, RelativeName]
    deployed: Configuration
    paper: Configuration
    reject: Configuration | None = None
    created: str = ""
    validation: dict[str, Any] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)


def _safe_part(folder: Path, name: str, what: str) -> Path:
    """``folder / name`` for a part named in deployment.json; it must stay inside the folder and exist."""
    if Path(name).is_absolute() or ".." in Path(name).parts:
        raise DeploymentError(f"{folder / DEPLOYMENT_FILE}: {what}: {name!r} must be a name inside the folder")
    path = folder / name
    if not path.exists():
        raise DeploymentError(f"{folder / DEPLOYMENT_FILE}: {what}: {name!r} is missing from the folder")
    return path


def is_deployment(folder: str | os.PathLike) -> bool:
    """True when ``folder`` is a deployed model folder (it has ``deployment.json``)."""
    return (Path(folder) / DEPLOYMENT_FILE).is_file()


def _plain_params(params: dict) -> dict:
    """Factory parameters from JSON: lists become tuples (``tempos``)."""
    return {str(k): (tuple(v) if isinstance(v, list) else v) for k, v in params.items()}


class Deployment:
    """A deployed model folder, read and checked (see the module docstring).

    Attributes
    ----------
    folder : Path
    spec : DeploymentSpec
    libraries : dict
        ``"regression"`` (always), ``"finetuned"`` and ``"multistep"`` (when present) -> BehaviourLibrary.
    parts : dict
        ``"calibration"``, ``"onset_prior"``, ``"rest_check"`` -> the loaded model (those present).
    """

    def __init__(self, folder: Path, spec: DeploymentSpec, libraries: dict, parts: dict) -> None:
        self.folder, self.spec, self.libraries, self.parts = folder, spec, libraries, parts

    @classmethod
    def load(cls, folder: str | os.PathLike) -> Deployment:
        """Read and check a deployed model folder; raises :class:`DeploymentError` (or the part's own
        ``ModelFormatError``) with one line naming the problem."""
        from dmp_recognition.dmp.library import BehaviourLibrary, read_json_checked

        folder = Path(folder)
        path = folder / DEPLOYMENT_FILE
        if not folder.is_dir():
            raise DeploymentError(f"model folder {folder} does not exist")
        if not path.is_file():
            raise DeploymentError(
                f"{folder} is not a deployed model folder (no {DEPLOYMENT_FILE}): train one with "
                "python -m dmp_recognition.cli.train --data DIR --out MODEL"
            )
        raw = read_json_checked(path, DeploymentError)
        if not isinstance(raw, dict) or raw.get("format") != DEPLOYMENT_FORMAT:
            raise DeploymentError(f"{path} is not a {DEPLOYMENT_FORMAT} file")
        if raw.get("version") != DEPLOYMENT_VERSION:
            raise DeploymentError(
                f"{path}: version {raw.get('version')!r} is not supported (this code reads "
                f"version {DEPLOYMENT_VERSION})"
            )
        try:
            spec = schema.validate(DeploymentSpec, raw)
        except schema.ConfigError as exc:
            raise DeploymentError(f"{path}: {exc}") from None
        except RecursionError:
            raise DeploymentError(f"{path}: nested too deeply") from None
        if "regression" not in spec.libraries:
            raise DeploymentError(f"{path}: libraries: needs the 'regression' library")
        libraries = {}
        for role, name in spec.libraries.items():
            lib_folder = folder if name == "." else _safe_part(folder, name, f"libraries.{role}")
            libraries[role] = BehaviourLibrary.load(lib_folder)
        parts = {}
        for conf_name in _configurations(spec):
            conf = getattr(spec, conf_name)
            if conf.library not in libraries:
                raise DeploymentError(
                    f"{path}: {conf_name}.library: {conf.library!r} is not in libraries {sorted(libraries)}"
                )
            for key, name in conf.files.items():
                if key not in parts:
                    parts[key] = _load_part(key, _safe_part(folder, name, f"{conf_name}.files.{key}"))
        dep = cls(folder, spec, libraries, parts)
        dep._check(path)
        return dep

    def _check(self, path: Path) -> None:
        """Consistency between the parts: one validation split, one set of behaviours, a buildable
        configuration."""
        from dmp_recognition.recognition.factory import make_recognizer
        from dmp_recognition.recognition.modes import MODES, ModeError

        ids = set(self.spec.validation_ids)
        for role, lib in self.libraries.items():
            if lib.validation_ids() != ids:
                raise DeploymentError(f"{path}: validation_ids do not match the {role} library's stored split")
            if list(lib.behaviours_) != list(self.spec.data.behaviours):
                raise DeploymentError(
                    f"{path}: data.behaviours {self.spec.data.behaviours} do not match the "
                    f"{role} library's {lib.behaviours_}"
                )
        tpl = self.parts.get("templates")
        if tpl is not None and abs(tpl.rate_hz - self.spec.data.rate_hz) > 1e-6 * self.spec.data.rate_hz:
            raise DeploymentError(
                f"{path}: templates: fitted at {tpl.rate_hz:g} Hz but data.rate_hz is {self.spec.data.rate_hz:g} Hz"
            )
        for conf_name in _configurations(self.spec):
            conf = getattr(self.spec, conf_name)
            if conf.mode not in MODES:
                raise DeploymentError(f"{path}: {conf_name}.mode: {conf.mode!r} is not a recognizer mode")
            lib, mode, params = self.configuration(conf_name)
            try:
                make_recognizer(lib, mode, **params)
            except (ModeError, ValueError, TypeError) as exc:
                raise DeploymentError(f"{path}: {conf_name}: {exc}") from None

    # ------------------------------------------------------------------ use
    def configuration(self, which: str = "deployed", paths: bool = False) -> tuple:
        """(library, mode, factory parameters with ``threshold`` and the model files) of the deployed
        configuration (``which="deployed"``), of paper mode (``"paper"``) or of the during-motion reject
        (``"reject"``, when the folder has it); the model files loaded, or with ``paths`` as the paths of their
        files (for JSON reports)."""
        conf = getattr(self.spec, which)
        params = {**_plain_params(conf.params), "threshold": float(conf.threshold)}
        params.update(
            {key: (str(self.folder / name) if paths else self.parts[key]) for key, name in conf.files.items()}
        )
        return self.libraries[conf.library], conf.mode, params

    def resolve(self, mode: str | None = None, paths: bool = False) -> tuple:
        """(library, mode, factory parameters) for ``mode``: None or ``"deployed"`` gives the deployed
        configuration, ``"paper"`` paper mode on the regression-trained library at Upsilon 1.9,
        ``"fused_reject"`` the folder's during-motion reject configuration (when it has one), any other mode its
        own defaults on the deployed configuration's library (parameters and threshold up to the caller)."""
        which = self.which(mode)
        if which is not None:
            return self.configuration(which, paths)
        return self.libraries[self.spec.deployed.library], mode, {}

    def which(self, mode: str | None) -> str | None:
        """The folder's configuration that ``mode`` names (``"deployed"``, ``"paper"``, ``"reject"``) or None
        (a mode the folder has no configuration of)."""
        if mode in (None, DEPLOYED):
            return "deployed"
        if mode == "paper":
            return "paper"
        if mode == "fused_reject" and self.spec.reject is not None:
            return "reject"
        return None

    def library_folder(self, which: str = "deployed") -> Path:
        """Folder of the library the configuration ``which`` runs on."""
        name = self.spec.libraries[getattr(self.spec, which).library]
        return self.folder if name == "." else self.folder / name

    def node_parameters(self, which: str = "deployed") -> dict:
        """The configuration as the recognizer node's parameters: ``model_path`` (the library folder), ``mode``,
        ``upsilon`` (the threshold) and ``mode_params`` (model files as absolute paths)."""
        conf = getattr(self.spec, which)
        mp = {k: (list(v) if isinstance(v, tuple) else v) for k, v in conf.params.items()}
        mp.update({key: str((self.folder / name).resolve()) for key, name in conf.files.items()})
        return {
            "model_path": str(self.library_folder(which).resolve()),
            "mode": conf.mode,
            "upsilon": float(conf.threshold),
            "mode_params": mp,
        }

    def describe(self) -> str:
        """One line: the deployed configuration and its validation figures."""
        d, v = self.spec.deployed, self.spec.validation
        extra = ", ".join(sorted(d.files)) or "no model files"
        hm = v.get("hm")
        return f"{d.mode} on the {d.library} library, threshold {d.threshold:.4g}, {extra}" + (
            f"; validation A {100 * v['accuracy']:.1f} %, E {100 * v['earliness_correct']:.1f} %, HM {hm:.3f}"
            if hm is not None
            else ""
        )


def _configurations(spec: DeploymentSpec) -> tuple:
    """Names of the configurations ``spec`` holds."""
    return ("deployed", "paper") + (("reject",) if spec.reject is not None else ())


def _load_part(key: str, path: Path):
    from dmp_recognition.recognition.cumulative_reject import RejectCurve, RejectCurveError
    from dmp_recognition.recognition.fusion import PrefixTemplates, PrefixTemplatesError
    from dmp_recognition.recognition.likelihood import CalibrationError, ResidualNoiseModel
    from dmp_recognition.recognition.onset_prior import OnsetPrior, OnsetPriorError
    from dmp_recognition.recognition.rest_check import RestCheck, RestCheckError

    loader = {
        "calibration": ResidualNoiseModel.load,
        "onset_prior": OnsetPrior.load,
        "rest_check": RestCheck.load,
        "templates": PrefixTemplates.load,
        "reject_curve": RejectCurve.load,
    }
    try:
        return loader[key](path)
    except (
        CalibrationError,
        OnsetPriorError,
        RestCheckError,
        PrefixTemplatesError,
        RejectCurveError,
        ValueError,
        KeyError,
        TypeError,
    ) as exc:
        raise DeploymentError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------------------------------------
# training and selection
@dataclass
class DeploySettings:
    """Training settings of a deployed folder (the ``train`` command line's options).

    Attributes
    ----------
    hidden : tuple of int (default: (32, 32))
    max_epochs : int (default: 3000)
        Regression epochs (early stopping on the validation split).
    finetune_epochs : int (default: 50)
        Trajectory fine-tuning epochs of the second library (0: no fine-tuned library).
    multistep_epochs : int (default: 400)
        Multi-step fine-tuning epochs (:mod:`dmp_recognition.dmp.multistep`) of the third library, started from
        the fine-tuned one (from the regression one without it; 0: no multi-step library).
    seed : int (default: 0)
        Network initialisation and validation split.
    init_seed : int or None (default: None = ``seed``)
        Network initialisation alone (the validation split stays the one ``seed`` draws).
    ensemble : int (default: 1)
        Members per behaviour: with K > 1 the fine-tuned and multi-step libraries are the mean of K trained from
        the initialisations ``init_seed`` (or ``seed``) + 0 .. K-1 on the same validation split
        (:mod:`dmp_recognition.dmp.ensemble`); K x the training time, a K x wider network per frame. The
        regression library (paper mode) stays the first member's.
    speed_threshold : float or None (default: None = the library's 0.05 m/s)
        Trimming threshold, m/s.
    progress : bool (default: False)
    """

    hidden: tuple = (32, 32)
    max_epochs: int = 3000
    finetune_epochs: int = DEFAULT_FINETUNE_EPOCHS
    multistep_epochs: int = DEFAULT_MULTISTEP_EPOCHS
    seed: int = 0
    init_seed: int | None = None
    ensemble: int = 1
    speed_threshold: float | None = None
    progress: bool = False
    selection: str = "default"


def _summary(row: dict) -> dict:
    return {
        k: row[k]
        for k in ("threshold", "accuracy", "earliness_correct", "earliness_all", "hm", "decided", SCORE)
        if k in row
    }


class _Selection:
    """Candidates run on the validation split; every choice is made here (see the module docstring)."""

    def __init__(
        self, libs: dict, train: list, rate_hz: float, log: Callable[[str], None], selection: str = "default"
    ) -> None:
        from dmp_recognition.evaluation import comparison as cmp

        if selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
        self.selection = selection
        from dmp_recognition.recognition.recognizer import model_speed_threshold

        self.cmp, self.libs, self.train, self.rate, self.log = cmp, libs, train, float(rate_hz), log
        self.fit_trials, self.val = cmp.validation_split(libs["regression"], train)
        for role, lb in libs.items():
            if lb.validation_ids() != libs["regression"].validation_ids():
                raise DeploymentError(f"the {role} library holds out other validation demonstrations")
        self.speed = model_speed_threshold(libs["regression"])
        self.report: dict = {"candidates": [], "included": {}, "rule": SELECTION_RULE}
        from dmp_recognition.evaluation.stress import stress_variants

        # the validation trials and their stress variants (same ids): (trials, onset delay in frames)
        self.sets = [(self.val, 0), *stress_variants(self.val).values()] if self.val else []

    def records(self, lb, mode: str, params: dict) -> list:
        """Records of the configuration on every set of :attr:`sets` (threshold inf)."""
        rec = self.make(lb, mode, **params)
        return [self.cmp.mode_records(rec, trials, onset_delay=delay) for trials, delay in self.sets]

    def point(self, record_sets: list) -> dict:
        """The operating point: the threshold whose HM averaged over the clean validation trials and their stress
        variants is highest (ties: the lowest); the clean validation summary there and that mean HM."""
        import numpy as np

        from dmp_recognition.evaluation.metrics import summarise, sweep

        curves = np.array(
            [[r["hm"] if math.isfinite(r["hm"]) else 0.0 for r in sweep(rs, self.cmp.THRESHOLDS)] for rs in record_sets]
        )
        mean = curves.mean(axis=0)
        k = int(np.argmax(mean))
        th = float(self.cmp.THRESHOLDS[k])
        row = {k2: v for k2, v in summarise(record_sets[0], th).items() if k2 != "per_trial"}
        row.update(threshold=th, hm_stressed_mean=float(mean[k]))
        return row

    def make(self, lb, mode: str, **params):
        from dmp_recognition.recognition.factory import make_recognizer

        params.setdefault("threshold", math.inf)
        return make_recognizer(lb, mode, rate_hz=self.rate, **params)

    def noise_model(self, lb, H: int, integrator: str):
        """Residual noise model of ``lb`` at horizon ``H`` on the validation trials, with its temperature."""
        from dmp_recognition.recognition.likelihood import (
            ResidualNoiseModel,
            collect_residuals,
            episode_from_trial,
            fit_temperature,
        )
        from dmp_recognition.recognition.reanchored import ReanchoredRollout

        window = self.make(lb, "paper").velocity_window
        eps = [episode_from_trial(t, self.speed, velocity_window=window) for t in self.val]
        res = collect_residuals(
            lb,
            eps,
            lambda: ReanchoredRollout(horizon=H, dt=1.0 / self.rate, integrator=integrator),
            velocity_window=window,
        )
        nm = ResidualNoiseModel.fit(
            res,
            dim=lb.dim_,
            max_lead=H,
            policy={"name": "reanchored", "horizon": H, "leads": "all", "rate_hz": self.rate, "integrator": integrator},
        )
        rv = self.cmp.mode_records(self.make(lb, "calibrated", calibration=nm, integrator=integrator), self.val)
        nm.temperature = fit_temperature([r.errors for r in rv], [r.labels.index(tuple(r.true_label)) for r in rv])
        nm.report = {"fitted_on": f"{len(self.val)} held-out training demonstrations", "temperature": nm.temperature}
        return nm

    def fused(self, lb, params: dict) -> tuple[dict, list, dict]:
        """The fused candidate on ``lb``: (factory parameters with the validation templates and the likelihood
        prefix weight, its records on every set of :attr:`sets`, report entries). The templates come from the
        gradient-training demonstrations only (:func:`~dmp_recognition.recognition.fusion.fused_validation`)."""
        from dmp_recognition.recognition.fusion import fused_validation

        fv = fused_validation(lb, self.fit_trials, self.sets, self.rate, params, self.speed)
        params = {**params, "templates": fv["templates"], "prefix_weight": float(fv["weight"]["weight"])}
        return params, fv["records"], {"prefix_weight": fv["weight"]}

    def deployed_templates(self, lb):
        """The templates the folder ships: every training trial's demonstration (Hz and m/s of the library)."""
        from dmp_recognition.recognition.fusion import PrefixTemplates

        tpl = PrefixTemplates.fit(self.train, lb.behaviours_, self.rate, self.speed)
        tpl.report = {"fitted_on": f"{len(self.train)} training trials (every training demonstration)"}
        return tpl

    def runs(self) -> list:
        """(library role, candidate name, mode, parameters) to score: the default configuration, or with
        ``selection="all"`` every candidate on every library."""
        if self.selection == "all":
            return [(role, *c) for role in self.libs for c in CANDIDATES]
        roles = [r for r in self.libs if r != "regression"] or ["regression"]
        return [(role, *c) for role in roles for c in CANDIDATES if c[0] == DEFAULT_CANDIDATE]

    def candidates(self) -> dict:
        """The candidates of :meth:`runs`; returns the best (by validation HM, ties to the earlier)."""
        best: dict[str, Any] | None = None
        for role, name, mode, params in self.runs():
            lb = self.libs[role]
            params = dict(params)
            t0 = time.process_time()
            extra: dict = {}
            if mode == "calibrated":
                params["calibration"] = self.noise_model(lb, int(params["horizon"]), str(params["integrator"]))
                params.pop("horizon")  # the calibration's
            if mode == "fused":
                params, rv, extra = self.fused(lb, params)
            else:
                rv = self.records(lb, mode, params)
            row = self.point(rv)
            entry = {
                "name": name,
                "library": role,
                "mode": mode,
                "validation": _summary(row),
                "cpu_s": time.process_time() - t0,
                **extra,
            }
            self.report["candidates"].append(entry)
            self.log(
                f"candidate {name} on the {role} library: validation HM {row['hm']:.3f} (with the stress "
                f"variants {row[SCORE]:.3f}) at threshold {row['threshold']:.4g}"
            )
            if best is None or row[SCORE] > best["row"][SCORE] + 1e-12:
                best = {
                    "entry": entry,
                    "row": row,
                    "records": rv,
                    "mode": mode,
                    "params": params,
                    "lib": lb,
                    "role": role,
                }
        if best is None:
            raise RuntimeError("no candidate configuration could be scored on the validation split")
        self.log(
            f"best of {len(self.report['candidates'])} candidates on validation: {best['entry']['name']} on "
            f"the {best['role']} library (HM {best['row']['hm']:.3f}; with the stress variants "
            f"{best['row'][SCORE]:.3f})"
        )
        return best

    def onset_prior(self, best: dict) -> dict:
        """Onset-prior weights tried offline on the best candidate; kept when the online validation HM gains."""
        from dmp_recognition.recognition.onset_prior import OnsetPrior

        lb = self.libs["regression"]
        prior = OnsetPrior.fit(self.fit_trials, behaviours=lb.behaviours_, speed_threshold=self.speed)
        rows = [{"weight": 0.0, "validation_hm": best["row"][SCORE]}]
        if best["mode"] == "paper":
            self.report["included"]["onset_prior"] = {"kept": False, "why": "paper mode takes no onset prior"}
            return best
        for w in PRIOR_WEIGHTS:
            rows.append(
                {
                    "weight": w,
                    "validation_hm": self.point(
                        [
                            self.cmp.with_onset_prior(rs, trials, prior, w)
                            for rs, (trials, _) in zip(best["records"], self.sets)
                        ]
                    )[SCORE],
                }
            )
        top = max(rows, key=lambda r: r["validation_hm"])
        kept, why = False, f"validation HM gains less than {PRIOR_MIN_GAIN} at every weight"
        if top["weight"] > 0 and top["validation_hm"] >= rows[0]["validation_hm"] + PRIOR_MIN_GAIN:
            params = {**best["params"], "onset_prior": prior, "onset_prior_weight": top["weight"]}
            rv = self.records(best["lib"], best["mode"], params)
            row = self.point(rv)
            if row[SCORE] >= best["row"][SCORE] + PRIOR_MIN_GAIN:
                kept, why = (
                    True,
                    (f"validation HM {best['row'][SCORE]:.3f} -> {row[SCORE]:.3f} at weight {top['weight']:g}"),
                )
                best = {**best, "params": params, "records": rv, "row": row}
            else:
                why = f"online validation HM {row[SCORE]:.3f} gains less than {PRIOR_MIN_GAIN}"
        self.report["included"]["onset_prior"] = {"kept": kept, "why": why, "weights": rows}
        return best

    def rest_check(self, best: dict) -> dict:
        """The rest check, kept when it tells left-out behaviours from known ones on validation (see above)."""
        from dmp_recognition.recognition.rest_check import DEFAULT_MARGIN, RestCheck

        lb = self.libs["regression"]
        info: dict = {"kept": False}
        self.report["included"]["rest_check"] = info
        if best["mode"] == "paper":
            info["why"] = "paper mode takes no rest check"
            return best
        if len(lb.behaviours_) < 2:
            info["why"] = "needs two behaviours or more to be judged"
            return best
        caught = {}
        for b in lb.behaviours_:
            known = [x for x in lb.behaviours_ if x != b]
            rc = RestCheck.fit(
                [t for t in self.fit_trials if t.behaviour != b], behaviours=known, speed_threshold=self.speed
            )
            rc.calibrate([t for t in self.val if t.behaviour != b])
            left = [t for t in self.val if t.behaviour == b]
            caught[b] = sum(rc.statistic(t) > rc.threshold for t in left) / len(left) if left else math.nan
        full = RestCheck.fit(self.fit_trials, behaviours=lb.behaviours_, speed_threshold=self.speed)
        stats = [full.statistic(t) for t in self.val]
        false = (
            sum(s > max(stats[:i] + stats[i + 1 :]) + DEFAULT_MARGIN for i, s in enumerate(stats)) / len(stats)
            if len(stats) > 1
            else 1.0
        )
        full.calibrate(self.val)
        mean_caught = float(
            sum(v for v in caught.values() if not math.isnan(v))
            / max(1, sum(not math.isnan(v) for v in caught.values()))
        )
        info.update(
            {"caught_left_out": caught, "mean_caught": mean_caught, "known_false": false, "threshold_m": full.threshold}
        )
        if mean_caught >= REST_MIN_CAUGHT and false <= REST_MAX_FALSE:
            info.update(
                kept=True,
                why=f"catches {100 * mean_caught:.0f} % of a left-out behaviour's validation "
                f"trials, wrongly rejects {100 * false:.0f} % of known ones",
            )
            params = {**best["params"], "rest_check": full}
            rv = self.records(best["lib"], best["mode"], params)
            best = {**best, "params": params, "records": rv, "row": self.point(rv)}
        else:
            info["why"] = (
                f"catches {100 * mean_caught:.0f} % of a left-out behaviour's validation trials "
                f"(needs {100 * REST_MIN_CAUGHT:.0f} %), wrongly rejects {100 * false:.0f} % of known "
                f"ones (at most {100 * REST_MAX_FALSE:.0f} %)"
            )
        return best

    def reject(self, best: dict) -> dict | None:
        """The during-motion reject of mode ``fused_reject`` calibrated on the clean validation records of the
        chosen fused configuration (see the module docstring): ``{"curve", "hold_threshold"}``, or None for
        another mode; its validation figures go into the report."""
        from dmp_recognition.evaluation.metrics import summarise
        from dmp_recognition.recognition import cumulative_reject as cr
        from dmp_recognition.recognition.factory import model_rate

        info: dict = {"available": False}
        self.report["reject"] = info
        if best["mode"] != "fused":
            info["why"] = f"mode {best['mode']} has no reject statistic (only the fused mode)"
            return None
        rv, th = best["records"][0], float(best["row"]["threshold"])
        b = float(best["entry"]["prefix_weight"]["residual_mean_m"])
        curve = cr.fit_curve(rv, b, model_rate(best["lib"]))
        armed = cr.with_ratio(rv, curve)
        curve.reject_threshold = self.cmp.reject_threshold_from(armed)
        hold = self.cmp.reject_threshold_from(armed, margin=1.0)
        curve.report = {**curve.report, "threshold_rule": "1.25 x the 95 % quantile of the trials' largest ratio"}
        held = cr.with_ratio(rv, curve, reject_threshold=curve.reject_threshold, hold_threshold=hold)
        out = self.cmp.reject_outcome(held, th)
        row = summarise(held, th)
        info.update(
            available=True,
            reject_threshold=curve.reject_threshold,
            hold_threshold=hold,
            known_rejected_before_decision=out["rejected"],
            known_undecided=out["undecided"],
            validation={k: row[k] for k in ("accuracy", "earliness_all", "hm", "decided")},
            why=f"on the {len(rv)} validation trials (known behaviours): {100 * out['rejected']:.1f} % rejected "
            f"before a decision, HM {row['hm']:.3f} (deployed: {best['row']['hm']:.3f})",
        )
        return {"curve": curve, "hold_threshold": hold}

    def paper_point(self) -> dict:
        """Paper mode on the regression library at the paper's Upsilon 1.9 (validation figures for reference)."""
        from dmp_recognition.evaluation.metrics import summarise
        from dmp_recognition.recognition.modes import PAPER_THRESHOLD

        rv = self.cmp.mode_records(self.make(self.libs["regression"], "paper"), self.val)
        return {k: v for k, v in summarise(rv, PAPER_THRESHOLD).items() if k != "per_trial"}


MIN_DEMONSTRATIONS = 3  # a behaviour holds out validation demonstrations from this many on (BehaviourLibrary)


def can_hold_out(trials: Sequence) -> bool:
    """True when the trials give a validation split: some behaviour has :data:`MIN_DEMONSTRATIONS` or more."""
    counts: dict = {}
    for t in trials:
        counts[t.behaviour] = counts.get(t.behaviour, 0) + 1
    return any(n >= MIN_DEMONSTRATIONS for n in counts.values())


def _json_params(params: dict) -> tuple[dict, dict]:
    """(JSON-able factory parameters, model objects by part name) of a chosen configuration."""
    plain, objects = {}, {}
    for k, v in params.items():
        if k in PART_FILES:
            if v is not None:
                objects[k] = v
        else:
            plain[k] = list(v) if isinstance(v, tuple) else v
    return plain, objects


def train_deployment(
    trials: Sequence,
    out: str | os.PathLike,
    settings: DeploySettings | None = None,
    *,
    data_name: str = "",
    source: str = "",
    rate_hz: float | None = None,
    log: Callable[[str], None] = print,
    before_write: Callable[[], None] | None = None,
) -> Deployment:
    """Train the libraries, choose the configuration on the validation split and write the deployed folder.

    Parameters
    ----------
    trials : sequence of Trial
        Labelled training trials (with trial ids); the validation split is held out of them.
    out : path
        Folder to write. It is replaced atomically (the caller decides whether an existing one may be replaced:
        ``python -m dmp_recognition.cli.train`` refuses without ``--force`` and keeps a backup).
    settings : DeploySettings, optional
    data_name, source : str
        Name of the data set (from its manifest) and where it came from, stored in ``deployment.json``.
    rate_hz : float, optional (default: measured from the trials' timestamps)
        Frame rate of the trials, Hz.
    log : callable
        Receives the report lines.
    before_write : callable, optional
        Called after training, before the folder is written (e.g. to check that ``out`` is still free).

    Returns
    -------
    Deployment
        The folder, read back and checked.
    """
    with _training_threads():
        return _train(trials, out, settings or DeploySettings(), data_name, source, rate_hz, log, before_write)


@contextlib.contextmanager
def _training_threads():
    """Torch's intra-op threads set to :data:`TRAIN_THREADS` for the duration (restored after)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(TRAIN_THREADS)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _train(trials, out, s: DeploySettings, data_name: str, source: str, rate_hz, log, before_write) -> Deployment:
    from dmp_recognition.dmp.library import DemonstrationError, demonstrations_from_trials

    trials = list(trials)
    if not trials:
        raise DemonstrationError("no training trials given")
    t_start, c_start = time.perf_counter(), time.process_time()
    kw: dict[str, Any] = {} if s.speed_threshold is None else {"speed_threshold": s.speed_threshold}
    demos = demonstrations_from_trials(trials)
    if int(s.ensemble) != s.ensemble or s.ensemble < 1:
        raise DemonstrationError(f"ensemble must be a whole number of members >= 1, got {s.ensemble!r}")
    timing: dict[str, float] = {}
    members = []
    init0 = s.seed if s.init_seed is None else s.init_seed
    for k in range(int(s.ensemble)):
        init = s.init_seed if k == 0 else init0 + k
        members.append(_train_libraries(demos, s, init, kw, timing))
    libs = dict(members[0])
    if len(members) > 1:
        from dmp_recognition.dmp.ensemble import ensemble_library

        for role in ("finetuned", "multistep"):
            if role in libs:
                libs[role] = ensemble_library([m[role] for m in members])
    about = (data_name, source, rate_hz)
    return _deploy(libs, trials, out, s.selection, about, log, before_write, timing, (t_start, c_start))


def _train_libraries(demos, s: DeploySettings, init_seed, kw: dict, timing: dict) -> dict:
    """One member's libraries (regression, fine-tuned, multi-step as ``s`` asks), adding their seconds to
    ``timing``."""
    from dmp_recognition.dmp.library import BehaviourLibrary

    t0 = time.perf_counter()
    reg = BehaviourLibrary(
        hidden=tuple(s.hidden), max_epochs=s.max_epochs, seed=s.seed, init_seed=init_seed, progress=s.progress, **kw
    )
    reg.fit(demos)
    timing["regression_s"] = timing.get("regression_s", 0.0) + time.perf_counter() - t0
    libs = {"regression": reg}
    if s.finetune_epochs > 0:
        t0 = time.perf_counter()
        libs["finetuned"] = reg.finetuned(demos, rollout_epochs=s.finetune_epochs)
        timing["finetune_s"] = timing.get("finetune_s", 0.0) + time.perf_counter() - t0
    if s.multistep_epochs > 0:
        from dmp_recognition.dmp.multistep import multistep_finetuned

        t0 = time.perf_counter()
        libs["multistep"] = multistep_finetuned(libs.get("finetuned", reg), demos, epochs=s.multistep_epochs)
        timing["multistep_s"] = timing.get("multistep_s", 0.0) + time.perf_counter() - t0
    return libs


def deploy_libraries(
    libraries: dict,
    trials: Sequence,
    out: str | os.PathLike,
    *,
    selection: str = "default",
    data_name: str = "",
    source: str = "",
    rate_hz: float | None = None,
    log: Callable[[str], None] = print,
    before_write: Callable[[], None] | None = None,
) -> Deployment:
    """The selection and folder of :func:`train_deployment` for libraries trained elsewhere (a library of your own
    training, another initialisation, an ensemble): the configuration chosen on their validation split, written
    to ``out``.

    Parameters
    ----------
    libraries : dict
        ``{"regression": lib, "finetuned": lib, "multistep": lib}``: the regression library (paper mode; required)
        and the candidates' libraries (either or both of the others), fitted on ``trials`` and all storing the
        same validation split by trial id.
    trials : sequence of Trial
        The training trials they were fitted on.
    out, selection, data_name, source, rate_hz, log, before_write
        As :func:`train_deployment` (``selection`` as :attr:`DeploySettings.selection`).
    """
    from dmp_recognition.dmp.library import DemonstrationError

    libs = {k: libraries[k] for k in LIBRARIES if k in libraries}
    if "regression" not in libs or set(libraries) - set(libs):
        raise DeploymentError(
            f"libraries must be a regression library and any of {[r for r in LIBRARIES if r != 'regression']}, "
            f"got {sorted(libraries)}"
        )
    ids = {r: lib.validation_ids() for r, lib in libs.items()}
    if len({frozenset(v) if v is not None else None for v in ids.values()}) != 1:
        raise DeploymentError("the libraries hold out different validation splits: they must share one")
    trials = list(trials)
    if not trials:
        raise DemonstrationError("no training trials given")
    started = (time.perf_counter(), time.process_time())
    with _training_threads():
        about = (data_name, source, rate_hz)
        return _deploy(libs, trials, out, selection, about, log, before_write, {"regression_s": 0.0}, started)


def _deploy(libs, trials, out, selection: str, about: tuple, log, before_write, timing: dict, started: tuple):
    """Choose the configuration on the validation split of ``libs`` and write the folder; ``about`` is (data name,
    source, rate in Hz or None), ``started`` the (wall, CPU) clocks at the start (``timing`` gets the selection's
    seconds and the totals)."""
    from dmp_recognition.dmp.library import DemonstrationError
    from dmp_recognition.preprocessing import stream_rate
    from dmp_recognition.recognition.modes import PAPER_THRESHOLD

    data_name, source, rate_hz = about
    t_start, c_start = started
    rate = stream_rate(trials) if rate_hz is None else float(rate_hz)
    reg = libs["regression"]
    t0 = time.perf_counter()
    sel = _Selection(libs, trials, rate, log, selection)
    if not sel.val:
        raise DemonstrationError(
            f"no validation demonstrations: a behaviour needs {MIN_DEMONSTRATIONS} demonstrations or more"
        )
    best = sel.rest_check(sel.onset_prior(sel.candidates()))
    reject = sel.reject(best)
    paper_val = sel.paper_point()
    timing["selection_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    timing["cpu_s"] = time.process_time() - c_start
    params = dict(best["params"])
    if "templates" in params:  # chosen with the gradient-training templates; the folder ships every trial's
        params["templates"] = sel.deployed_templates(best["lib"])
    plain, objects = _json_params(params)
    files = {k: PART_FILES[k] for k in objects}
    role = best["role"]
    used = {"regression"} | {role}
    spec = {
        "format": DEPLOYMENT_FORMAT,
        "version": DEPLOYMENT_VERSION,
        "created": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "data": {
            "name": data_name or "training trials",
            "source": source,
            "rate_hz": rate,
            "units": reg.units,
            "train_trials": len(trials),
            "behaviours": list(reg.behaviours_),
            "speed_threshold": reg.speed_threshold,
        },
        "validation_ids": sorted(reg.validation_ids() or ()),
        "libraries": {r: LIBRARY_FOLDERS[r] for r in LIBRARIES if r in used},
        "deployed": {
            "library": role,
            "mode": best["mode"],
            "threshold": float(best["row"]["threshold"]),
            "params": plain,
            "files": files,
        },
        "paper": {"library": "regression", "mode": "paper", "threshold": PAPER_THRESHOLD, "params": {}, "files": {}},
        **_reject_spec(reject, role, best, plain, files, objects),
        "validation": {**_summary(best["row"]), "trials": len(sel.val), "candidate": best["entry"]["name"]},
        "report": {
            **sel.report,
            "paper_validation_at_1.9": paper_val,
            "timing": timing,
            **({"ensemble": ens} if (ens := libs[role].training_report_.get("ensemble")) else {}),
        },
    }
    if before_write is not None:
        before_write()
    folder = write_deployment(out, spec, libs, objects)
    dep = Deployment.load(folder)
    _print_report(dep, timing, log)
    return dep


def _reject_spec(reject: dict | None, role: str, best: dict, plain: dict, files: dict, objects: dict) -> dict:
    """``{"reject": configuration}`` of the during-motion reject: the deployed configuration (``plain``
    parameters, model ``files``) in mode ``fused_reject`` with its hold and curve (added to ``objects``), or {}."""
    if reject is None:
        return {}
    objects["reject_curve"] = reject["curve"]
    return {
        "reject": {
            "library": role,
            "mode": "fused_reject",
            "threshold": float(best["row"]["threshold"]),
            "params": {**plain, "hold_threshold": float(reject["hold_threshold"])},
            "files": {**files, "reject_curve": PART_FILES["reject_curve"]},
        }
    }


def write_deployment(out: str | os.PathLike, spec: dict, libs: dict, objects: dict) -> Path:
    """Write a deployed folder atomically: every part into a temporary sibling folder (``deployment.json``
    last), which then takes the place of ``out`` (an existing ``out`` is renamed aside first and deleted after).
    Returns the folder."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.deploy-tmp-{os.getpid()}"
    old = out.parent / f".{out.name}.deploy-old-{os.getpid()}"
    for stale in (tmp, old):
        shutil.rmtree(stale, ignore_errors=True)
    try:
        libs["regression"].save(tmp)
        for role, lib in libs.items():
            if role != "regression" and role in spec["libraries"]:
                lib.save(tmp / spec["libraries"][role])
        for key, obj in objects.items():
            obj.save(tmp / PART_FILES[key])
        from dmp_recognition.recognition.model_files import write_json

        write_json(tmp / DEPLOYMENT_FILE, spec)
        if out.exists() and not (out.is_dir() and not any(out.iterdir())):
            os.rename(out, old)
        elif out.exists():
            out.rmdir()
        os.rename(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return out


def _print_report(dep: Deployment, timing: dict, log: Callable[[str], None]) -> None:
    s = dep.spec
    log(
        f"{s.data.name}: {s.data.train_trials} training trials at {s.data.rate_hz:g} Hz, behaviours "
        f"{', '.join(s.data.behaviours)}; validation split: {len(s.validation_ids)} held-out demonstrations"
    )
    log(f"deployed: {dep.describe()}")
    pv = s.report.get("paper_validation_at_1.9", {})
    if pv:
        log(
            f"paper mode (regression library, Upsilon 1.9) on validation: A {100 * pv['accuracy']:.1f} %, "
            f"E {100 * pv['earliness_correct']:.1f} %, HM {pv['hm']:.3f}"
        )
    for key, info in s.report.get("included", {}).items():
        log(f"{key.replace('_', ' ')}: {'included' if info.get('kept') else 'left out'} ({info.get('why', '')})")
    rj = s.report.get("reject", {})
    if rj.get("available"):
        log(
            f"during-motion reject (mode fused_reject): reject threshold {rj['reject_threshold']:.3g}, hold "
            f"{rj['hold_threshold']:.3g}; {rj['why']}"
        )
    lib_role = s.deployed.library
    about = {
        "finetuned": " (trajectory fine-tuned copy of the regression library)",
        "multistep": " (multi-step fine-tuned copy of the trajectory fine-tuned library)",
    }
    ens = s.report.get("ensemble")
    members = f"; the mean of {ens['members']} members, initialisations {ens['init_seeds']}" if ens else ""
    log(f"library: {lib_role}{about.get(lib_role, ' (regression only)')}{members}")
    log(
        f"time: {timing['total_s']:.0f} s (regression {timing['regression_s']:.0f} s, fine-tuning "
        f"{timing.get('finetune_s', 0):.0f} s, multi-step {timing.get('multistep_s', 0):.0f} s, selection "
        f"{timing['selection_s']:.0f} s; CPU {timing['cpu_s']:.0f} s) -> {dep.folder}"
    )
