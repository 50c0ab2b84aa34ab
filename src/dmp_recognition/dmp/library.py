"""A library of learned behaviours: learning by demonstration (paper sections 3.2-3.3) and model files.

One :class:`~dmp_recognition.dmp.network.ForcingNetwork` per behaviour is trained on all of that
behaviour's demonstrations on every object, in each demonstration's object-centred frame.

Model files
-----------
A model is a folder with two files, so that loading never executes code:

- ``metadata.json``: format name and version, dimension, K, D, behaviour names, network architecture,
  training hyper-parameters and report, and the SHA-256 of the weights file;
- ``weights.pt``: ``{behaviour name: state dict}`` of tensors only, read with
  ``torch.load(..., weights_only=True)``.

Loading checks the format, version, every metadata field's type and range (activation name, finite positive K
and D, sizes), the digest, the architecture and every tensor's shape, finiteness and magnitude, and raises
:class:`ModelFormatError` with a message naming what is wrong. Saving is atomic: a crash leaves the old model.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import io
import json
import math
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import torch
from pydantic import ConfigDict, Field
from tqdm.auto import tqdm

from dmp_recognition import preprocessing as pp
from dmp_recognition import schema
from dmp_recognition.dmp.dynamics import DEFAULT_K, forcing_targets
from dmp_recognition.dmp.network import ACTIVATIONS, ForcingNetwork, StackedForcing
from dmp_recognition.dmp.rollout import rollout

MODEL_FORMAT = "dmp_recognition.behaviour_library"
MODEL_VERSION = 1
MODEL_UNITS = ("m",)  # position units the recognizer works in (speeds m/s, errors m)


class ModelFormatError(ValueError):
    """A model file is missing, corrupt, truncated or incompatible."""


class DemonstrationError(ValueError):
    """Demonstrations passed to :meth:`BehaviourLibrary.fit` are malformed."""


@dataclass
class Demonstration:
    """One labelled demonstration.

    Parameters
    ----------
    t : array, shape (T,)
        Times, seconds, uniformly sampled.
    x : array, shape (T, D)
        Positions (m), world frame; NaN rows (occlusion) are interpolated.
    goal : array, shape (D,)
        Position of the object acted upon (m); the demonstration is learned relative to it.
    behaviour : str
        Behaviour label.
    trial_id : str, optional
        Id of the trial it comes from (stored in the model's validation split).
    """

    t: np.ndarray
    x: np.ndarray
    goal: np.ndarray
    behaviour: str
    trial_id: str | None = None


def demonstrations_from_trials(trials: Sequence) -> list[Demonstration]:
    """Demonstrations from labelled :class:`~dmp_recognition.datasets.trials.Trial` s (goal = labelled object)."""
    demos = []
    for tr in trials:
        if tr.behaviour is None or tr.object is None:
            raise DemonstrationError(f"trial {tr.trial_id} has no behaviour/object label")
        demos.append(Demonstration(tr.t, tr.hand, tr.object_position(tr.object), tr.behaviour, tr.trial_id))
    return demos


class BehaviourLibrary:
    """Learned behaviours (one forcing network each) sharing K, D and the spatial dimension.

    Hyper-parameters are stored as given; :meth:`fit` sets the learned state (attributes ending in ``_``).

    Parameters
    ----------
    K : float, optional (default: 10)
        Spring constant of equation (1), 1/s^2.
    D : float, optional (default: 2 sqrt(K))
        Damping of equation (1), 1/s (critically damped by default).
    hidden : tuple of int, optional (default: (32, 32))
        Hidden layer widths of each forcing network (32 x 32 tanh: as accurate as 64 x 64 on the reaching set,
        61.7 % vs 60.8 % at Upsilon = 1.9, and 3-4x cheaper to roll out).
    activation : str, optional (default: "tanh")
    speed_threshold : float, optional (default: 0.05)
        Trimming threshold, m/s (the paper's 0.05 m/s); None disables trimming.
    smoothing_window : float, optional (default: 0.2)
        Savitzky-Golay window of the differentiator, seconds.
    max_epochs : int, optional (default: 3000)
    learning_rate : float, optional (default: 3e-3)
        Adam step size.
    weight_decay : float, optional (default: 1e-4)
    patience : int, optional (default: 300)
        Early stopping: epochs without validation improvement before stopping.
    val_fraction : float, optional (default: 0.2)
        Fraction of each behaviour's demonstrations held out for validation (whole demonstrations).
    seed : int, optional (default: 0)
        Seed of the validation split and the network initialisation.
    init_seed : int, optional (default: None = ``seed``)
        Seed of the network initialisation alone: libraries trained with one ``seed`` and different
        ``init_seed`` hold out the same validation demonstrations (seed spread, ensembles).
    rollout_epochs : int, optional (default: 0)
        Epochs of trajectory fine-tuning after the regression on eq. (5) targets: the network is trained
        further so that integrating eq. (1) (RK4, the demonstration's sampling period) from each
        demonstration's onset state (velocity estimated causally, as the recognizer sees it) reproduces the
        demonstration (mean squared position error, with the eq. (5) regression loss kept as a regulariser).
        0 keeps the paper's training (regression only).
    rollout_learning_rate : float, optional (default: 1e-3)
    rollout_patience : int, optional (default: 40)
    progress : bool, optional (default: True)
        Show a progress bar.
    units : str, optional (default: "m")
        Position units of the demonstrations (stored in the model, checked on load: metres only).

    Attributes set by :meth:`fit` (and stored): ``rate_hz_`` (the demonstrations' frame rate, Hz; None for a
    model written before rates were stored) and the validation split by trial id
    (:meth:`validation_ids`).
    """

    def __init__(
        self,
        K: float = DEFAULT_K,
        D: float | None = None,
        hidden: tuple = (32, 32),
        activation: str = "tanh",
        speed_threshold: float | None = pp.DEFAULT_SPEED_THRESHOLD,
        smoothing_window: float = pp.DEFAULT_SMOOTHING_WINDOW,
        max_epochs: int = 3000,
        learning_rate: float = 3e-3,
        weight_decay: float = 1e-4,
        patience: int = 300,
        val_fraction: float = 0.2,
        seed: int = 0,
        init_seed: int | None = None,
        rollout_epochs: int = 0,
        rollout_learning_rate: float = 1e-3,
        rollout_patience: int = 40,
        progress: bool = True,
        units: str = "m",
    ) -> None:
        self.K = float(K)
        self.D = float(2.0 * math.sqrt(K) if D is None else D)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.speed_threshold = speed_threshold
        self.smoothing_window = float(smoothing_window)
        self.max_epochs = int(max_epochs)
        self.learning_rate = float(learning_rate)
        self.weight_decay = float(weight_decay)
        self.patience = int(patience)
        self.val_fraction = float(val_fraction)
        self.seed = int(seed)
        self.init_seed = None if init_seed is None else int(init_seed)
        self.rollout_epochs = int(rollout_epochs)
        self.rollout_learning_rate = float(rollout_learning_rate)
        self.rollout_patience = int(rollout_patience)
        self.progress = progress
        if units not in MODEL_UNITS:
            raise DemonstrationError(f"units {units!r} are not supported: positions must be in metres ('m')")
        self.units = units
        self.rate_hz_: float | None = None
        self.behaviours_: list[str] = []
        self.networks_: dict[str, ForcingNetwork] = {}
        self.dim_: int | None = None
        self.training_report_: dict = {}
        self._stacked: StackedForcing | None = None

    # ------------------------------------------------------------------ learning
    def training_samples(self, demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
        """(z, f) pairs of one demonstration: trimmed, object-centred, differentiated, eq. (5).

        Returns
        -------
        z : array, shape (N, 2D)
            Object-centred position (m) and velocity (m/s).
        f : array, shape (N, D)
            Forcing targets (m).
        """
        t = np.asarray(demo.t, dtype=float)
        x = np.asarray(demo.x, dtype=float)
        goal = np.asarray(demo.goal, dtype=float)
        if x.ndim != 2 or t.ndim != 1 or x.shape[0] != t.shape[0]:
            raise DemonstrationError(
                f"demonstration of {demo.behaviour!r}: t (T,) and x (T, D) do not match ({t.shape}, {x.shape})"
            )
        if x.shape[0] == 0:
            raise DemonstrationError(f"demonstration of {demo.behaviour!r} is empty")
        if goal.shape != (x.shape[1],):
            raise DemonstrationError(
                f"demonstration of {demo.behaviour!r}: goal must have shape ({x.shape[1]},), got {goal.shape}"
            )
        if not np.all(np.isfinite(goal)):
            raise DemonstrationError(f"demonstration of {demo.behaviour!r}: object position is NaN/inf")
        try:
            xs, v, a = pp.differentiate(t, x, window_s=self.smoothing_window)
            if self.speed_threshold is not None:
                start, stop = pp.trim_by_speed(t, x, self.speed_threshold, self.smoothing_window)
            else:
                start, stop = 0, t.shape[0]
        except pp.PreprocessingError as exc:
            raise DemonstrationError(f"demonstration of {demo.behaviour!r}: {exc}") from exc
        xr = pp.to_object_frame(xs[start:stop], goal)
        f = forcing_targets(xr, v[start:stop], a[start:stop], self.K, self.D)
        return np.hstack([xr, v[start:stop]]), f

    def fit(self, demonstrations: Sequence[Demonstration]) -> BehaviourLibrary:
        """Learn one forcing network per behaviour label found in ``demonstrations``; returns self."""
        demos = list(demonstrations)
        if not demos:
            raise DemonstrationError("no demonstrations given")
        dims = {np.asarray(d.x).shape[-1] if np.asarray(d.x).ndim == 2 else None for d in demos}
        if len(dims) != 1 or None in dims:
            raise DemonstrationError(f"all demonstrations must be (T, D) arrays of one dimension D, got {dims}")
        dim = dims.pop()
        assert dim is not None  # None was refused above
        by_behaviour: dict[str, list[Demonstration]] = {}
        for d in demos:
            by_behaviour.setdefault(str(d.behaviour), []).append(d)
        self.behaviours_ = sorted(by_behaviour, key=lambda b: [d.behaviour for d in demos].index(b))
        self.dim_ = dim
        self.networks_ = {}
        self.training_report_ = {"behaviours": {}}
        t_start = time.perf_counter()
        torch.manual_seed(self.seed if self.init_seed is None else self.init_seed)
        bar = tqdm(
            total=len(self.behaviours_) * (self.max_epochs + self.rollout_epochs),
            disable=not self.progress,
            desc="training forcing networks",
            unit="epoch",
            leave=False,
        )
        for b_index, name in enumerate(self.behaviours_):
            net, report = self._fit_one(name, by_behaviour[name], dim, b_index, bar)
            self.networks_[name] = net
            self.training_report_["behaviours"][name] = report
        bar.close()
        self.rate_hz_ = float(np.median([1.0 / pp.uniform_dt(d.t) for d in demos]))  # checked by training_samples
        self.training_report_["seconds"] = time.perf_counter() - t_start
        self._stacked = None
        return self

    def _fit_one(self, name: str, demos: list, dim: int, b_index: int, bar) -> tuple[ForcingNetwork, dict]:
        rng = np.random.default_rng(self.seed + 1000 * b_index)
        samples = [self.training_samples(d) for d in demos]
        n_val = int(round(self.val_fraction * len(samples))) if len(samples) >= 3 else 0
        order = rng.permutation(len(samples))
        val_idx, train_idx = order[:n_val], order[n_val:]
        z_tr = np.vstack([samples[i][0] for i in train_idx])
        f_tr = np.vstack([samples[i][1] for i in train_idx])
        net = ForcingNetwork(dim, self.hidden, self.activation)
        net.set_normalisation(z_tr, f_tr)

        def tensors(idx) -> tuple[torch.Tensor, torch.Tensor]:
            z = np.vstack([samples[i][0] for i in idx])
            f = np.vstack([samples[i][1] for i in idx])
            zn = (torch.as_tensor(z) - net.in_mean) / net.in_std
            fn = (torch.as_tensor(f) - net.out_mean) / net.out_std
            return zn, fn

        zt, ft = tensors(train_idx)
        zv, fv = tensors(val_idx) if n_val else (zt, ft)
        opt = torch.optim.Adam(net.parameters(), lr=self.learning_rate, weight_decay=self.weight_decay)
        best, best_state, best_epoch, epoch = math.inf, None, 0, 0
        for epoch in range(1, self.max_epochs + 1):
            opt.zero_grad()
            loss = torch.mean((net.normalised_forward(zt) - ft) ** 2)
            loss.backward()
            opt.step()
            if epoch % 10 == 0 or epoch == self.max_epochs:
                with torch.no_grad():
                    val = float(torch.mean((net.normalised_forward(zv) - fv) ** 2))
                if val < best - 1e-7:
                    best, best_epoch = val, epoch
                    best_state = {k: v.clone() for k, v in net.state_dict().items()}
                elif epoch - best_epoch >= self.patience:
                    bar.update(self.max_epochs - epoch + 1)
                    break
            bar.update(1)
        if best_state is not None:
            net.load_state_dict(best_state)
        rollout_report = {}
        if self.rollout_epochs > 0:
            rollout_report = self._finetune_rollouts(
                net, [demos[i] for i in train_idx], [demos[i] for i in val_idx], zt, ft, bar
            )
        else:
            bar.update(0)
        net.eval()
        ids = [demos[i].trial_id for i in val_idx]
        return net, {
            **rollout_report,
            "validation_ids": [str(i) for i in ids] if None not in ids else None,
            "demonstrations": len(samples),
            "train_demos": int(len(train_idx)),
            "val_demos": int(n_val),
            "train_samples": int(zt.shape[0]),
            "epochs": epoch,
            "best_epoch": best_epoch,
            "val_mse_normalised": best,
            "train_mse_normalised": float(loss.detach()),
        }

    def _rollout_targets(self, demos: list) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, float]:
        """Onset states, padded target paths (B, T, D) and mask (B, T) of demonstrations, object-centred."""
        from dmp_recognition.recognition.recognizer import onset_state

        x0s, v0s, paths, dts = [], [], [], []
        for d in demos:
            t, x, goal = np.asarray(d.t, float), np.asarray(d.x, float), np.asarray(d.goal, float)
            xs, _, _ = pp.differentiate(t, x, window_s=self.smoothing_window)
            start, stop = (
                (0, t.shape[0])
                if self.speed_threshold is None
                else pp.trim_by_speed(t, x, self.speed_threshold, self.smoothing_window)
            )
            filled, _ = pp.fill_gaps(t, x)
            x0, v0 = onset_state(t, filled, start)
            x0s.append(x0 - goal)
            v0s.append(v0)
            paths.append(xs[start:stop] - goal)
            dts.append(pp.uniform_dt(t))
        T = max(p.shape[0] for p in paths)
        dim = paths[0].shape[1]
        target = np.zeros((len(paths), T, dim))
        mask = np.zeros((len(paths), T))
        for i, p in enumerate(paths):
            target[i, : p.shape[0]] = p
            mask[i, : p.shape[0]] = 1.0
        return (
            torch.as_tensor(np.array(x0s)),
            torch.as_tensor(np.array(v0s)),
            torch.as_tensor(target),
            torch.as_tensor(mask),
            float(np.median(dts)),
        )

    def _torch_rollout(
        self, net: ForcingNetwork, x0: torch.Tensor, v0: torch.Tensor, steps: int, dt: float
    ) -> torch.Tensor:
        """Differentiable RK4 integration of eq. (1), same scheme as :func:`~dmp_recognition.dmp.rollout.rollout`:
        positions (N, steps + 1, D), m, the start included."""
        from dmp_recognition.dmp.multistep import torch_predictions  # the one torch integrator (imports this module)

        return torch.cat([x0[:, None], torch_predictions(net, x0, v0, steps, dt, self.K, self.D, "rk4")], dim=1)

    def _finetune_rollouts(
        self, net: ForcingNetwork, train: list, val: list, zt: torch.Tensor, ft: torch.Tensor, bar
    ) -> dict:
        x0, v0, target, mask, dt = self._rollout_targets(train)
        vx0, vv0, vtarget, vmask, _ = self._rollout_targets(val) if val else (x0, v0, target, mask, dt)
        steps, vsteps = target.shape[1] - 1, vtarget.shape[1] - 1
        scale = float(torch.mean(target**2))  # m^2, makes the trajectory loss ~1 at the start

        def traj_loss(xx0, vv0, tt, mm, n_steps) -> torch.Tensor:
            sim = self._torch_rollout(net, xx0, vv0, n_steps, dt)
            se = ((sim - tt) ** 2).sum(-1) * mm
            return se.sum() / mm.sum() / scale

        opt = torch.optim.Adam(net.parameters(), lr=self.rollout_learning_rate)
        with torch.no_grad():
            best = float(traj_loss(vx0, vv0, vtarget, vmask, vsteps))
        first = best
        best_state = {k: v.clone() for k, v in net.state_dict().items()}
        best_epoch, epoch = 0, 0
        for epoch in range(1, self.rollout_epochs + 1):
            opt.zero_grad()
            loss = traj_loss(x0, v0, target, mask, steps) + 0.1 * torch.mean((net.normalised_forward(zt) - ft) ** 2)
            loss.backward()
            opt.step()
            bar.update(1)
            with torch.no_grad():
                val_loss = float(traj_loss(vx0, vv0, vtarget, vmask, vsteps))
            if val_loss < best - 1e-6:
                best, best_epoch = val_loss, epoch
                best_state = {k: v.clone() for k, v in net.state_dict().items()}
            elif epoch - best_epoch >= self.rollout_patience:
                bar.update(self.rollout_epochs - epoch)
                break
        net.load_state_dict(best_state)
        rms = math.sqrt(best * scale)
        return {
            "rollout_epochs": epoch,
            "rollout_best_epoch": best_epoch,
            "rollout_val_rms_m_before": math.sqrt(first * scale),
            "rollout_val_rms_m": rms,
        }

    def finetuned(self, demonstrations: Sequence[Demonstration], rollout_epochs: int = 200) -> BehaviourLibrary:
        """A copy of this regression-trained library with ``rollout_epochs`` of trajectory fine-tuning (see the
        class docstring) on ``demonstrations``, the ones it was fitted on: what :meth:`fit` with
        ``rollout_epochs`` gives, without repeating the regression stage. The validation split (stored by trial
        id) is kept: the same demonstrations are held out. Raises :class:`DemonstrationError` when the library
        is already fine-tuned, stores no split by trial id, or a behaviour has no training demonstration."""
        import copy

        self._check_fitted()
        if self.rollout_epochs:
            raise DemonstrationError("the library is already trajectory fine-tuned")
        val_ids = self.validation_ids()
        if val_ids is None:
            raise DemonstrationError(
                "the library stores no validation split by trial id: refit it on demonstrations with trial ids"
            )
        out = copy.deepcopy(self)
        out.rollout_epochs = int(rollout_epochs)
        out._stacked = None
        t_start = time.perf_counter()
        demos = list(demonstrations)
        bar = tqdm(
            total=len(out.behaviours_) * out.rollout_epochs,
            disable=not self.progress,
            desc="fine-tuning forcing networks",
            unit="epoch",
            leave=False,
        )
        for name in out.behaviours_:
            mine = [d for d in demos if str(d.behaviour) == name]
            train = [d for d in mine if str(d.trial_id) not in val_ids]
            val = [d for d in mine if str(d.trial_id) in val_ids]
            if not train:
                raise DemonstrationError(f"no training demonstration of behaviour {name!r} among those given")
            net = out.networks_[name]
            samples = [out.training_samples(d) for d in train]
            zt = (torch.as_tensor(np.vstack([s[0] for s in samples])) - net.in_mean) / net.in_std
            ft = (torch.as_tensor(np.vstack([s[1] for s in samples])) - net.out_mean) / net.out_std
            out.training_report_["behaviours"][name].update(out._finetune_rollouts(net, train, val, zt, ft, bar))
            net.eval()
        bar.close()
        out.training_report_["finetune_seconds"] = time.perf_counter() - t_start
        return out

    # ------------------------------------------------------------------ use
    def _check_fitted(self) -> int:
        """The spatial dimension D of the fitted library; RuntimeError when it is not fitted."""
        if not self.networks_ or self.dim_ is None:
            raise RuntimeError("the behaviour library is not fitted (call fit or load)")
        return self.dim_

    @property
    def stacked(self) -> StackedForcing:
        """All networks stacked for batched numpy evaluation (behaviour order of ``behaviours_``)."""
        self._check_fitted()
        if self._stacked is None:
            members = int(self.training_report_.get("ensemble", {}).get("members", 1))
            self._stacked = StackedForcing([self.networks_[b] for b in self.behaviours_], members=members)
        return self._stacked

    def behaviour_index(self, name: str) -> int:
        """Index of behaviour ``name``; raises KeyError with the known names."""
        self._check_fitted()
        try:
            return self.behaviours_.index(name)
        except ValueError:
            raise KeyError(f"unknown behaviour {name!r}; the library has {self.behaviours_}") from None

    def forcing(self, behaviour: str, z: np.ndarray) -> np.ndarray:
        """f(z) (m) of one behaviour for states z of shape (N, 2D)."""
        dim = self._check_fitted()
        i = self.behaviour_index(behaviour)
        z = np.asarray(z, dtype=float)
        if z.ndim != 2 or z.shape[1] != 2 * dim:
            raise ValueError(f"z must have shape (N, {2 * dim}), got {z.shape}")
        full = np.zeros((len(self.behaviours_),) + z.shape)
        full[i] = z
        return self.stacked(full)[i]

    def simulate(
        self,
        x0: np.ndarray,
        v0: np.ndarray,
        goals: np.ndarray,
        steps: int,
        dt: float,
        behaviours: Sequence[str] | None = None,
        substeps: int = 1,
    ) -> np.ndarray:
        """Roll out every behaviour on every goal from one observed state (world frame).

        Parameters
        ----------
        x0, v0 : array, shape (D,)
            Observed hand position (m) and velocity (m/s), world frame.
        goals : array, shape (n, D)
            Object centres (m).
        steps : int
            Samples after the initial one.
        dt : float
            Sampling period, seconds.
        behaviours : list of str, optional
            Subset of behaviours to keep in the output (all are integrated).

        Returns
        -------
        xs : array, shape (steps + 1, m, n, D)
            Predicted hand positions (world frame, m).
        """
        self._check_fitted()
        goals = np.atleast_2d(np.asarray(goals, dtype=float))
        x0 = np.asarray(x0, dtype=float)
        v0 = np.asarray(v0, dtype=float)
        if x0.shape != (self.dim_,) or v0.shape != (self.dim_,) or goals.shape[1] != self.dim_:
            raise ValueError(f"x0, v0 must be ({self.dim_},) and goals (n, {self.dim_})")
        m, n = len(self.behaviours_), goals.shape[0]
        xr = np.broadcast_to(x0 - goals, (m, n, self.dim_))
        vr = np.broadcast_to(v0, (m, n, self.dim_))
        xs, _ = rollout(self.stacked, xr, vr, steps, dt, self.K, self.D, substeps)
        xs = xs + goals[None, None]
        if behaviours is not None:
            xs = xs[:, [self.behaviour_index(b) for b in behaviours]]
        return xs

    # ------------------------------------------------------------------ files
    def metadata(self) -> dict:
        """JSON-serialisable description of the library (everything but the weights)."""
        self._check_fitted()
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "dim": self.dim_,
            "K": self.K,
            "D": self.D,
            "units": self.units,
            "rate_hz": self.rate_hz_,
            "behaviours": list(self.behaviours_),
            "hidden": list(self.hidden),
            "activation": self.activation,
            "hyperparameters": {
                "speed_threshold": self.speed_threshold,
                "smoothing_window": self.smoothing_window,
                "max_epochs": self.max_epochs,
                "learning_rate": self.learning_rate,
                "weight_decay": self.weight_decay,
                "patience": self.patience,
                "val_fraction": self.val_fraction,
                "seed": self.seed,
                **({} if self.init_seed is None else {"init_seed": self.init_seed}),
                "rollout_epochs": self.rollout_epochs,
                "rollout_learning_rate": self.rollout_learning_rate,
                "rollout_patience": self.rollout_patience,
            },
            "training": self.training_report_,
        }

    def validation_ids(self) -> set | None:
        """Ids of the demonstrations held out from gradient training (the validation split), or None when the
        model does not store them (trained before ids were stored, or on demonstrations without ids)."""
        per = [r.get("validation_ids") for r in self.training_report_.get("behaviours", {}).values()]
        if not per or any(v is None for v in per):
            return None
        return {str(i) for v in per for i in v}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the library to folder ``path`` (metadata.json + weights.pt) atomically; returns the folder.

        Both files are written (and flushed to disk) into a temporary sibling folder, which then takes the place of
        ``path`` in one atomic rename (an exchange with the old folder when there is one, which is then deleted). A
        crash or a failure at any point leaves either the old model or the new one at ``path``, never a mix.
        """
        self._check_fitted()
        folder = Path(path)
        buf = io.BytesIO()
        torch.save({b: self.networks_[b].state_dict() for b in self.behaviours_}, buf)
        data = buf.getvalue()
        meta = self.metadata()
        meta["weights_sha256"] = hashlib.sha256(data).hexdigest()
        write_folder_atomically(folder, {"weights.pt": data, "metadata.json": json.dumps(meta, indent=1).encode()})
        return folder

    @classmethod
    def load(cls, path: str | os.PathLike) -> BehaviourLibrary:
        """Read a library written by :meth:`save`; raises :class:`ModelFormatError` on any problem (missing or
        corrupt files, metadata out of range, weights that do not match it or are non-finite or implausibly large).
        """
        folder = Path(path)
        if not folder.is_dir():
            raise ModelFormatError(f"model folder {folder} does not exist")
        meta_path, weights_path = folder / "metadata.json", folder / "weights.pt"
        spec = _read_metadata(meta_path)
        states = _read_weights(weights_path, spec)
        lib = cls(
            K=spec.K,
            D=spec.D,
            hidden=tuple(spec.hidden),
            activation=spec.activation,
            progress=False,
            **_hyperparameters(spec.hyperparameters, meta_path),
        )
        lib.dim_, lib.behaviours_ = spec.dim, list(spec.behaviours)
        lib.units, lib.rate_hz_ = spec.units, spec.rate_hz
        lib.training_report_ = spec.training
        for b in spec.behaviours:
            lib.networks_[b] = _network(states[b], spec, b, weights_path)
        return lib


# ---------------------------------------------------------------------------------------------------------------
# model files: atomic writes, checked reads
# ---------------------------------------------------------------------------------------------------------------
#: largest hidden layer width / number of hidden layers / dimension / behaviours a model file may declare
MAX_WIDTH, MAX_LAYERS, MAX_DIM, MAX_BEHAVIOURS = 4096, 16, 64, 1000
#: largest magnitude of any stored parameter (weights, biases, normalisation statistics); trained networks hold
#: values of order 1, so anything near this is a corrupt or tampered file
MAX_PARAMETER = 1e6
_RENAME_EXCHANGE = 2  # renameat2 flag (Linux)


@dataclass
class _Hyper:
    """Training hyper-parameters as stored in ``metadata.json`` (every one optional; others are ignored)."""

    __pydantic_config__ = ConfigDict(extra="ignore", allow_inf_nan=False)

    speed_threshold: Annotated[float, Field(gt=0, le=1e6)] | None = None
    smoothing_window: Annotated[float, Field(gt=0, le=1e3)] | None = None
    max_epochs: Annotated[int, Field(ge=0, le=10**9)] | None = None
    learning_rate: Annotated[float, Field(gt=0, le=1e3)] | None = None
    weight_decay: Annotated[float, Field(ge=0, le=1e3)] | None = None
    patience: Annotated[int, Field(ge=0, le=10**9)] | None = None
    val_fraction: Annotated[float, Field(ge=0, lt=1)] | None = None
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    init_seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    rollout_epochs: Annotated[int, Field(ge=0, le=10**9)] | None = None
    rollout_learning_rate: Annotated[float, Field(gt=0, le=1e3)] | None = None
    rollout_patience: Annotated[int, Field(ge=0, le=10**9)] | None = None


@dataclass
class _ModelSpec:
    """What ``metadata.json`` must hold, with types and ranges (keys this reader does not use are ignored)."""

    __pydantic_config__ = ConfigDict(extra="ignore", allow_inf_nan=False)

    format: str
    version: int
    dim: Annotated[int, Field(ge=1, le=MAX_DIM)]
    K: Annotated[float, Field(gt=0, le=1e6)]
    D: Annotated[float, Field(gt=0, le=1e6)]
    behaviours: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1, max_length=MAX_BEHAVIOURS)]
    hidden: Annotated[list[Annotated[int, Field(ge=1, le=MAX_WIDTH)]], Field(max_length=MAX_LAYERS)]
    activation: Literal[tuple(ACTIVATIONS)]  # type: ignore[valid-type]
    weights_sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    hyperparameters: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    units: str = "m"
    rate_hz: Annotated[float, Field(gt=0, le=1e5)] | None = None


def read_json_checked(path: Path, error=ModelFormatError):
    """JSON of ``path``; a missing, unreadable or invalid file, or nesting too deep for the parser, is ``error``."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path} is missing") from None
    except RecursionError:
        raise error(f"{path} is not valid JSON: nested too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise error(f"{path} is not valid JSON: {exc}") from None


def _read_metadata(meta_path: Path) -> _ModelSpec:
    meta = read_json_checked(meta_path)
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        raise ModelFormatError(f"{meta_path} is not a {MODEL_FORMAT} model")
    if meta.get("version") != MODEL_VERSION:
        raise ModelFormatError(
            f"{meta_path}: model version {meta.get('version')} is not supported "
            f"(this code reads version {MODEL_VERSION})"
        )
    try:
        spec = schema.validate(_ModelSpec, meta)
    except schema.ConfigError as exc:
        raise ModelFormatError(f"{meta_path}: {exc}") from None
    except RecursionError:
        raise ModelFormatError(f"{meta_path}: nested too deeply") from None
    if len(set(spec.behaviours)) != len(spec.behaviours):
        raise ModelFormatError(f"{meta_path}: behaviours: a name appears twice ({spec.behaviours})")
    if spec.units not in MODEL_UNITS:
        raise ModelFormatError(f"{meta_path}: units {spec.units!r} are not supported (positions must be in metres)")
    return spec


def _hyperparameters(hyper: dict, meta_path: Path) -> dict:
    try:
        h = schema.validate(_Hyper, hyper, where="hyperparameters")
    except schema.ConfigError as exc:
        raise ModelFormatError(f"{meta_path}: {exc}") from None
    out = {}
    for f in dataclasses.fields(_Hyper):
        if f.name not in hyper:
            continue
        if hyper[f.name] is None and f.name != "speed_threshold":  # None is only "trimming disabled"
            raise ModelFormatError(f"{meta_path}: hyperparameters.{f.name}: must be a number (got None)")
        out[f.name] = getattr(h, f.name)
    return out


def _read_weights(weights_path: Path, spec: _ModelSpec) -> dict:
    try:
        data = weights_path.read_bytes()
    except OSError as exc:
        raise ModelFormatError(f"cannot read {weights_path}: {exc}") from None
    if hashlib.sha256(data).hexdigest() != spec.weights_sha256:
        raise ModelFormatError(f"{weights_path} is corrupt or truncated (SHA-256 does not match metadata)")
    try:
        states = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises many types for bad pickles; all mean "not a weights file"
        raise ModelFormatError(f"{weights_path} is not a tensor-only weights file: {exc}") from None
    if not isinstance(states, dict) or set(states) != set(spec.behaviours):
        raise ModelFormatError(f"{weights_path}: behaviours do not match metadata {spec.behaviours}")
    return states


def _network(state, spec: _ModelSpec, name: str, weights_path: Path) -> ForcingNetwork:
    """One behaviour's network from its state dict, checked: shapes, finiteness, magnitudes, a finite output."""
    net = ForcingNetwork(spec.dim, tuple(spec.hidden), spec.activation)
    expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    if not isinstance(state, dict) or {k: tuple(getattr(v, "shape", ())) for k, v in state.items()} != expected:
        raise ModelFormatError(
            f"{weights_path}: tensors of behaviour {name!r} do not match the architecture "
            f"in metadata (dim {spec.dim}, hidden {list(spec.hidden)})"
        )
    if not all(isinstance(v, torch.Tensor) and v.is_floating_point() for v in state.values()):
        raise ModelFormatError(f"{weights_path}: behaviour {name!r} has tensors that are not floating point")
    if not all(torch.isfinite(v).all() for v in state.values()):
        raise ModelFormatError(f"{weights_path}: behaviour {name!r} has non-finite weights")
    big = max(float(v.abs().max()) if v.numel() else 0.0 for v in state.values())
    if big > MAX_PARAMETER:
        raise ModelFormatError(
            f"{weights_path}: behaviour {name!r} has a parameter of magnitude {big:.3g} "
            f"(more than {MAX_PARAMETER:g}: corrupt or not a trained network)"
        )
    if not all(float(state[k].min()) > 0 for k in ("in_std", "out_std")):
        raise ModelFormatError(f"{weights_path}: behaviour {name!r} has a zero or negative normalisation scale")
    net.load_state_dict(state)
    net.eval()
    with torch.no_grad():
        out = net(net.in_mean[None])
    if not bool(torch.isfinite(out).all()):
        raise ModelFormatError(f"{weights_path}: behaviour {name!r} gives a non-finite forcing term")
    return net


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap the paths ``a`` and ``b`` (Linux renameat2 RENAME_EXCHANGE); False when unsupported."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def write_folder_atomically(folder: str | os.PathLike, files: dict) -> Path:
    """Make ``folder`` hold exactly ``files`` (name -> bytes) in one atomic step (see :meth:`BehaviourLibrary.save`).

    The files are written and flushed into a temporary sibling folder ``.<name>.tmp-<pid>``; that folder is renamed
    to ``folder`` (or, when ``folder`` exists, exchanged with it atomically and the old contents deleted). Where the
    file system cannot exchange, the old folder is renamed aside first (a crash between the two renames leaves the
    old model at ``.<name>.old-<pid>``). Leftovers of an interrupted save are removed by the next one.
    """
    folder = Path(folder)
    parent = folder.parent
    parent.mkdir(parents=True, exist_ok=True)
    for stale in list(parent.glob(f".{folder.name}.tmp-*")) + list(parent.glob(f".{folder.name}.old-*")):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = parent / f".{folder.name}.tmp-{os.getpid()}"
    tmp.mkdir()
    try:
        for name, payload in files.items():
            with open(tmp / name, "wb") as fh:
                fh.write(payload)
                fh.flush()
                os.fsync(fh.fileno())
        _fsync_dir(tmp)
        _swap_into_place(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # the new files' folder on failure, the old model's on success
    _fsync_dir(parent)
    return folder


def _swap_into_place(tmp: Path, folder: Path) -> None:
    if not folder.exists():
        os.rename(tmp, folder)
        return
    if not folder.is_dir():
        raise ModelFormatError(f"{folder} exists and is not a model folder")
    if _exchange(tmp, folder):
        return
    old = folder.parent / f".{folder.name}.old-{os.getpid()}"
    os.rename(folder, old)
    os.rename(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)
