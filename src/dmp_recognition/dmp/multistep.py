"""Multi-step training: fine-tune the forcing networks on the error the re-anchored recognizer scores.

The re-anchored recognizer (:mod:`~dmp_recognition.recognition.reanchored`) starts every hypothesis at every
observed frame k from the observed position and the causal velocity estimate, integrates equation (1) ``H``
steps of the stream's period and compares the predictions of frames k + 1 ... k + H with the observations.
:func:`multistep_finetuned` trains each behaviour's network on that error: from every state of every
training demonstration (trimmed motion, object-centred), a differentiable rollout in torch with the
recognizer's integrator (midpoint or RK4) at the demonstration's rate, loss = squared position error summed
over the leads 1 ... H (mean over states, normalised by its value before training), plus the equation (5)
regression loss as a regulariser. The velocity at each state is the causal estimate over the last 5 frames of
the demonstration (frames before the trimmed onset included); the recognizer restarts its estimator at the
onset, so its first few velocities after the onset use fewer frames. Early stopping on the library's stored
validation split (by trial id), as for the trajectory fine-tuning of
:meth:`~dmp_recognition.dmp.library.BehaviourLibrary.finetuned`.

It starts from any fitted library (regression-trained or trajectory fine-tuned), so an existing model is
fine-tuned in seconds::

    python -m dmp_recognition.dmp.multistep --data DIR --model MODEL --out MODEL_MULTISTEP
    python -m dmp_recognition.dmp.multistep --lasa --model MODEL --out MODEL_MULTISTEP
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from collections.abc import Sequence

import numpy as np
import torch

from dmp_recognition import preprocessing as pp
from dmp_recognition.dmp.library import BehaviourLibrary, Demonstration, DemonstrationError

INTEGRATORS = ("midpoint", "rk4")
DEFAULT_EPOCHS = 400  # early stopping ends most behaviours well before (docs/comparison/transfer.md)
DEFAULT_LEARNING_RATE = 1e-3  # chosen over 3e-4 by the fused mode's validation HM on all five transfer sets


def multistep_windows(
    lib: BehaviourLibrary, demos: Sequence[Demonstration], horizon: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, float]:
    """Start states and targets of every re-anchored prediction in ``demos``.

    Returns
    -------
    x0, v0 : tensors, shape (N, D)
        Object-centred observed position (m) and causal velocity estimate (m/s) at every frame of the trimmed
        motions that has at least one later frame.
    target : tensor, shape (N, H, D)
        Object-centred observed positions (m) of the next ``horizon`` frames (zero-padded past the end).
    mask : tensor, shape (N, H)
        1 where the target frame exists (inside the trimmed motion).
    dt : float
        Median sampling period of the demonstrations, s.
    """
    xs0, vs0, tgts, masks, dts = [], [], [], [], []
    for d in demos:
        t, goal = np.asarray(d.t, float), np.asarray(d.goal, float)
        x, _ = pp.fill_gaps(t, np.asarray(d.x, float))
        start, stop = (
            (0, t.shape[0])
            if lib.speed_threshold is None
            else pp.trim_by_speed(t, x, lib.speed_threshold, lib.smoothing_window)
        )
        est = pp.CausalVelocityEstimator()
        for k in range(max(0, start - est.window + 1), start):
            est.push(t[k], x[k])
        for k in range(start, stop - 1):
            est.push(t[k], x[k])
            v = est.velocity()
            n = min(horizon, stop - 1 - k)
            tgt = np.zeros((horizon, x.shape[1]))
            tgt[:n] = x[k + 1 : k + 1 + n] - goal
            m = np.zeros(horizon)
            m[:n] = 1.0
            xs0.append(x[k] - goal)
            vs0.append(np.zeros(x.shape[1]) if v is None else v)
            tgts.append(tgt)
            masks.append(m)
        dts.append(pp.uniform_dt(t))
    if not xs0:
        raise DemonstrationError("no demonstration has two frames of motion to predict from")
    return (
        torch.as_tensor(np.array(xs0)),
        torch.as_tensor(np.array(vs0)),
        torch.as_tensor(np.array(tgts)),
        torch.as_tensor(np.array(masks)),
        float(np.median(dts)),
    )


def torch_predictions(
    net, x0: torch.Tensor, v0: torch.Tensor, horizon: int, dt: float, K: float, D: float, integrator: str
) -> torch.Tensor:
    """Differentiable ``horizon``-step integration of equation (1) from (x0, v0) (m, m/s), step ``dt`` (s), with
    the recognizer's ``integrator``; returns positions (N, H, D) in metres after 1 ... H steps."""

    def acc(x, v):
        return -K * x - D * v + K * net(torch.cat([x, v], dim=-1))

    x, v, out = x0, v0, []
    for _ in range(horizon):
        a1 = acc(x, v)
        if integrator == "midpoint":
            xm, vm = x + 0.5 * dt * v, v + 0.5 * dt * a1
            x, v = x + dt * vm, v + dt * acc(xm, vm)
        else:
            x2, v2 = x + 0.5 * dt * v, v + 0.5 * dt * a1
            a2 = acc(x2, v2)
            x3, v3 = x + 0.5 * dt * v2, v + 0.5 * dt * a2
            a3 = acc(x3, v3)
            x4, v4 = x + dt * v3, v + dt * a3
            a4 = acc(x4, v4)
            x = x + (dt / 6.0) * (v + 2 * v2 + 2 * v3 + v4)
            v = v + (dt / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)
        out.append(x)
    return torch.stack(out, dim=1)


def _train_one(lib, net, train, val, epochs, horizon, integrator, lr, patience, regression_weight) -> dict:
    x0, v0, tgt, mask, dt = multistep_windows(lib, train, horizon)
    vx0, vv0, vtgt, vmask, _ = multistep_windows(lib, val, horizon) if val else (x0, v0, tgt, mask, dt)
    samples = [lib.training_samples(d) for d in train]
    zt = (torch.as_tensor(np.vstack([s[0] for s in samples])) - net.in_mean) / net.in_std
    ft = (torch.as_tensor(np.vstack([s[1] for s in samples])) - net.out_mean) / net.out_std

    def sse(a, b, c, m) -> torch.Tensor:  # summed squared error over leads, mean over states, m^2
        pred = torch_predictions(net, a, b, horizon, dt, lib.K, lib.D, integrator)
        return (((pred - c) ** 2).sum(-1) * m).sum() / a.shape[0]

    with torch.no_grad():
        scale = max(float(sse(x0, v0, tgt, mask)), 1e-12)
        best = first = float(sse(vx0, vv0, vtgt, vmask))
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    best_epoch = epoch = 0
    for epoch in range(1, epochs + 1):
        opt.zero_grad()
        loss = sse(x0, v0, tgt, mask) / scale
        if regression_weight > 0:
            loss = loss + regression_weight * torch.mean((net.normalised_forward(zt) - ft) ** 2)
        loss.backward()
        opt.step()
        with torch.no_grad():
            val_loss = float(sse(vx0, vv0, vtgt, vmask))
        if val_loss < best * (1 - 1e-5):
            best, best_epoch = val_loss, epoch
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        elif epoch - best_epoch >= patience:
            break
    net.load_state_dict(best_state)
    net.eval()
    return {
        "multistep_epochs": epoch,
        "multistep_best_epoch": best_epoch,
        "multistep_val_rms_m_before": math.sqrt(first / horizon),
        "multistep_val_rms_m": math.sqrt(best / horizon),
        "multistep_states": int(x0.shape[0]),
    }


def multistep_finetuned(
    lib: BehaviourLibrary,
    demonstrations: Sequence[Demonstration],
    epochs: int = DEFAULT_EPOCHS,
    horizon: int = 3,
    integrator: str = "midpoint",
    learning_rate: float = DEFAULT_LEARNING_RATE,
    patience: int = 40,
    regression_weight: float = 0.1,
) -> BehaviourLibrary:
    """A copy of ``lib`` with every network fine-tuned on the multi-step prediction error (module docstring).

    Parameters
    ----------
    lib : BehaviourLibrary
        Fitted library storing its validation split by trial id (regression-trained or already fine-tuned).
    demonstrations : sequence of Demonstration
        The demonstrations ``lib`` was fitted on (the stored validation ids select the early-stopping split).
    epochs : int
        Maximum full-batch Adam epochs per behaviour.
    horizon : int
        H, frames predicted ahead from every state (the recognizer's horizon).
    integrator : {"midpoint", "rk4"}
        The recognizer's integration scheme.
    learning_rate : float
        Adam step size.
    patience : int
        Epochs without validation improvement before stopping.
    regression_weight : float
        Weight of the equation (5) regression loss (standardised units) kept as a regulariser.

    Raises
    ------
    DemonstrationError
        Bad parameters, no stored validation split, or a behaviour without training demonstrations.
    """
    if integrator not in INTEGRATORS:
        raise DemonstrationError(f"integrator must be one of {list(INTEGRATORS)}, got {integrator!r}")
    if int(horizon) != horizon or horizon < 1 or int(epochs) != epochs or epochs < 1:
        raise DemonstrationError(f"horizon and epochs must be whole numbers >= 1, got {horizon!r}, {epochs!r}")
    if not (learning_rate > 0 and patience >= 1 and regression_weight >= 0):
        raise DemonstrationError("need learning_rate > 0, patience >= 1 and regression_weight >= 0")
    lib._check_fitted()
    val_ids = lib.validation_ids()
    if val_ids is None:
        raise DemonstrationError("the library stores no validation split by trial id: refit it with trial ids")
    out = copy.deepcopy(lib)
    out._stacked = None
    t_start = time.perf_counter()
    demos = list(demonstrations)
    for name in out.behaviours_:
        mine = [d for d in demos if str(d.behaviour) == name]
        train = [d for d in mine if str(d.trial_id) not in val_ids]
        val = [d for d in mine if str(d.trial_id) in val_ids]
        if not train:
            raise DemonstrationError(f"no training demonstration of behaviour {name!r} among those given")
        rep = _train_one(
            out, out.networks_[name], train, val, int(epochs), int(horizon), integrator,
            float(learning_rate), int(patience), float(regression_weight),
        )  # fmt: skip
        out.training_report_["behaviours"][name].update(rep)
    out.training_report_["multistep"] = {
        "epochs": int(epochs),
        "horizon": int(horizon),
        "integrator": integrator,
        "learning_rate": float(learning_rate),
        "regression_weight": float(regression_weight),
        "seconds": time.perf_counter() - t_start,
    }
    return out


def main(argv: list | None = None) -> int:
    """Entry point: multi-step fine-tuning of a saved library on the training split it was fitted on."""
    p = argparse.ArgumentParser(prog="multistep", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="trial folder (manifest.json); its 'train' split is used")
    src.add_argument("--lasa", action="store_true", help="LASA handwriting (4 demos per shape)")
    p.add_argument("--model", required=True, help="library folder fitted on that split")
    p.add_argument("--out", required=True, help="library folder to write (must not exist)")
    p.add_argument("--epochs", type=int, default=DEFAULT_EPOCHS, help=f"maximum epochs (default {DEFAULT_EPOCHS})")
    p.add_argument("--horizon", type=int, default=3, help="frames predicted ahead (default 3)")
    p.add_argument("--integrator", choices=INTEGRATORS, default="midpoint", help="default midpoint")
    p.add_argument("--learning-rate", type=float, default=DEFAULT_LEARNING_RATE)
    a = p.parse_args(argv)
    from pathlib import Path

    from dmp_recognition.dmp.library import demonstrations_from_trials

    if Path(a.out).exists():
        print(f"multistep: error: --out {a.out} already exists", file=sys.stderr)
        return 2
    if a.lasa:
        from dmp_recognition.datasets.lasa import load_lasa

        ts = load_lasa()
    else:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
    lib = BehaviourLibrary.load(a.model)
    try:
        out = multistep_finetuned(
            lib, demonstrations_from_trials(ts.split("train")), a.epochs, a.horizon, a.integrator, a.learning_rate
        )
    except DemonstrationError as exc:
        print(f"multistep: error: {exc}", file=sys.stderr)
        return 2
    out.save(a.out)
    for b in out.behaviours_:
        r = out.training_report_["behaviours"][b]
        print(
            f"{b}: validation rms {1000 * r['multistep_val_rms_m_before']:.2f} -> {1000 * r['multistep_val_rms_m']:.2f}"
            f" mm per lead, best epoch {r['multistep_best_epoch']}"
        )
    print(f"{out.training_report_['multistep']['seconds']:.1f} s -> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
