"""Ensembles of forcing networks: the mean forcing term of K libraries trained from K initialisations.

Each behaviour's K networks (same inputs, same widths) are folded exactly into one
:class:`~dmp_recognition.dmp.network.ForcingNetwork` whose hidden layers are K x as wide: the first layers side by
side (each member's input standardisation folded into its rows), every further hidden layer block-diagonal, and
the output layer the members' mean (their output de-standardisation folded in). The result is an ordinary
library: it is saved, loaded and evaluated by every tool unchanged, and its training report says how many members
it holds (``training_report_["ensemble"]``), so that online evaluation
(:class:`~dmp_recognition.dmp.network.StackedForcing` with ``members``) runs the K members side by side in the
same batched products instead of the dense folded network: K x one member's multiply-adds, not K^2 in the
block-diagonal layers. The per-frame cost is measured by ``bench/bench_modes_update.py --model``, the accuracy in
the transfer report (``bench/ensemble_study.py``).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch

from dmp_recognition.dmp.network import ForcingNetwork

#: largest difference (m) allowed between the folded network and the members' mean on a probe batch
FOLD_TOLERANCE = 1e-9


class EnsembleError(ValueError):
    """Members that cannot be averaged (different behaviours, widths, validation splits, ...)."""


def fold_networks(networks: Sequence[ForcingNetwork]) -> ForcingNetwork:
    """One network computing the mean of ``networks`` (same dimension, activation and hidden widths; m)."""
    nets = list(networks)
    if not nets:
        raise EnsembleError("an ensemble needs at least one network")
    shapes = {(n.dim, n.hidden, n.activation) for n in nets}
    if len(shapes) != 1:
        raise EnsembleError(f"members must share dimension, hidden widths and activation, got {sorted(shapes)}")
    k = len(nets)
    widths = nets[0].hidden
    out = ForcingNetwork(nets[0].dim, tuple(w * k for w in widths), nets[0].activation)
    layers = [m for m in out.net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for p in out.parameters():
            p.zero_()
        for i, net in enumerate(nets):
            own = [m for m in net.net if isinstance(m, torch.nn.Linear)]
            rows = [slice(i * w, (i + 1) * w) for w in widths]
            first = own[0]
            layers[0].weight[rows[0]] = first.weight / net.in_std
            layers[0].bias[rows[0]] = first.bias - first.weight @ (net.in_mean / net.in_std)
            for j in range(1, len(widths)):
                layers[j].weight[rows[j], rows[j - 1]] = own[j].weight
                layers[j].bias[rows[j]] = own[j].bias
            last = own[-1]
            layers[-1].weight[:, rows[-1]] = last.weight * net.out_std[:, None] / k
            layers[-1].bias.add_((last.bias * net.out_std + net.out_mean) / k)
    out.eval()
    return out


def ensemble_library(libraries: Sequence, probe_seed: int = 0):
    """A :class:`~dmp_recognition.dmp.library.BehaviourLibrary` whose every behaviour's forcing term is the mean
    of ``libraries``' (fitted on the same demonstrations with the same validation split; the first one's other
    attributes and training report are kept, with ``training_report_["ensemble"]`` added). The fold is checked
    on a probe batch to :data:`FOLD_TOLERANCE`."""
    libs = list(libraries)
    if not libs:
        raise EnsembleError("an ensemble needs at least one library")
    first = libs[0]
    for lib in libs[1:]:
        for what, a, b in (
            ("behaviours", first.behaviours_, lib.behaviours_),
            ("dimension", first.dim_, lib.dim_),
            ("spring and damping", (first.K, first.D), (lib.K, lib.D)),
            ("speed threshold", first.speed_threshold, lib.speed_threshold),
            ("validation split", first.validation_ids(), lib.validation_ids()),
        ):
            if a != b:
                raise EnsembleError(f"members differ in their {what}: {a!r} and {b!r}")
    ens = copy.deepcopy(first)
    ens.networks_ = {b: fold_networks([lib.networks_[b] for lib in libs]) for b in first.behaviours_}
    ens.hidden = ens.networks_[first.behaviours_[0]].hidden
    ens._stacked = None
    ens.training_report_ = {
        **copy.deepcopy(first.training_report_),
        "ensemble": {"members": len(libs), "init_seeds": [_init_seed(lib) for lib in libs]},
    }
    gen = torch.Generator().manual_seed(probe_seed)
    z = torch.randn(64, 2 * int(first.dim_), dtype=torch.float64, generator=gen) * 0.3
    with torch.no_grad():
        for b in first.behaviours_:
            mean = sum(lib.networks_[b](z) for lib in libs) / len(libs)
            err = float((ens.networks_[b](z) - mean).abs().max())
            if not err <= FOLD_TOLERANCE:
                raise EnsembleError(f"the folded network of {b} differs from the members' mean by {err:.3g} m")
    return ens


def _init_seed(lib) -> int:
    return int(lib.seed if lib.init_seed is None else lib.init_seed)
