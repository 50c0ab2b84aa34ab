"""The learned forcing term f(z; w): one feed-forward torch network per behaviour (paper section 3.3).

Training uses torch modules; online rollouts use :class:`StackedForcing`, the same networks' weights stacked over
behaviours (float32) and evaluated with batched torch matrix products on preallocated buffers shared with numpy,
so all m behaviours x n objects are evaluated in one call without per-module overhead.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

ACTIVATIONS = {"tanh": (nn.Tanh, torch.Tensor.tanh_), "relu": (nn.ReLU, torch.Tensor.relu_)}  # module, in place


class ForcingNetwork(nn.Module):
    """MLP z = [x, xdot] (2D inputs, object-centred m and m/s) -> f (D outputs, m).

    Inputs and outputs are standardised with statistics stored as buffers (part of the state dict).

    Parameters
    ----------
    dim : int
        Spatial dimension D.
    hidden : tuple of int, optional (default: (32, 32))
        Widths of the hidden layers.
    activation : str, optional (default: "tanh")
        "tanh" or "relu".
    """

    # standardisation buffers (registered in __init__, saved in the state dict)
    in_mean: torch.Tensor
    in_std: torch.Tensor
    out_mean: torch.Tensor
    out_std: torch.Tensor

    def __init__(self, dim: int, hidden: tuple = (32, 32), activation: str = "tanh") -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}")
        self.dim = int(dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        layers: list[nn.Module] = []
        width = 2 * self.dim
        for h in self.hidden:
            layers += [nn.Linear(width, h), ACTIVATIONS[activation][0]()]
            width = h
        layers.append(nn.Linear(width, self.dim))
        self.net = nn.Sequential(*layers)
        self.register_buffer("in_mean", torch.zeros(2 * self.dim, dtype=torch.float64))
        self.register_buffer("in_std", torch.ones(2 * self.dim, dtype=torch.float64))
        self.register_buffer("out_mean", torch.zeros(self.dim, dtype=torch.float64))
        self.register_buffer("out_std", torch.ones(self.dim, dtype=torch.float64))
        self.double()

    def set_normalisation(self, z: np.ndarray, f: np.ndarray) -> None:
        """Store standardisation statistics of training inputs ``z`` (N, 2D) and targets ``f`` (N, D)."""
        eps = 1e-6
        self.in_mean.copy_(torch.as_tensor(z.mean(0)))
        self.in_std.copy_(torch.as_tensor(np.maximum(z.std(0), eps)))
        self.out_mean.copy_(torch.as_tensor(f.mean(0)))
        self.out_std.copy_(torch.as_tensor(np.maximum(f.std(0), eps)))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """f(z) in metres for z of shape (..., 2D)."""
        return self.net((z - self.in_mean) / self.in_std) * self.out_std + self.out_mean

    def normalised_forward(self, zn: torch.Tensor) -> torch.Tensor:
        """Network output in standardised units (used by the training loss)."""
        return self.net(zn)


class StackedForcing:
    """Batched evaluation of m same-shaped :class:`ForcingNetwork` s at once.

    ``__call__(z)`` takes z of shape (m, N, 2D) (row i is evaluated by network i) and returns (m, N, D).
    The layers are evaluated in ``dtype`` (default float32: 4-5x faster batched matrix products and tanh
    than float64; the forcing term is ~0.1-1 m, so float32's 1e-7 relative precision is ~1e-8 m); inputs
    and outputs are float64. The evaluation itself is :meth:`forward_components` on component-major states
    (m, 2D, N), which the rollout steppers call on their own preallocated buffers (:meth:`buffers`): the same
    operations on the same shapes, so both give bit-identical results.
    """

    def __init__(self, networks: list, dtype=np.float32) -> None:
        if not networks:
            raise ValueError("need at least one network")
        shapes = {(n.dim, n.hidden, n.activation) for n in networks}
        if len(shapes) != 1:
            raise ValueError(f"networks must share dim, hidden widths and activation, got {shapes}")
        self.dim, self.hidden, activation = shapes.pop()
        self._act = ACTIVATIONS[activation][1]
        self.weights: list[np.ndarray] = []
        self.biases: list[np.ndarray] = []
        linears = [[m for m in net.net if isinstance(m, nn.Linear)] for net in networks]
        for k in range(len(linears[0])):
            self.weights.append(np.stack([lin[k].weight.detach().numpy().T for lin in linears]))
            self.biases.append(np.stack([lin[k].bias.detach().numpy()[None, :] for lin in linears]))

        def buf(name: str) -> np.ndarray:
            return np.stack([getattr(n, name).detach().numpy()[None, :] for n in networks])

        self.in_mean, self.in_std = buf("in_mean"), buf("in_std")
        self.out_mean, self.out_std = buf("out_mean"), buf("out_std")
        # fold the input standardisation into the first layer: W' = W / std, b' = b - (mean / std) W
        w0 = self.weights[0] / np.swapaxes(self.in_std, 1, 2)
        self.biases[0] = self.biases[0] - np.matmul(self.in_mean / self.in_std, self.weights[0])
        self.weights[0] = w0
        # fold the output de-standardisation into the last layer
        self.weights[-1] = self.weights[-1] * self.out_std
        self.biases[-1] = self.biases[-1] * self.out_std + self.out_mean
        self.weights = [np.ascontiguousarray(w, dtype=dtype) for w in self.weights]
        self.biases = [np.ascontiguousarray(b, dtype=dtype) for b in self.biases]
        self.dtype = dtype
        self.m = len(networks)
        # torch views: hidden layers (m, in, out) and (m, 1, out); the last layer transposed, (m, D, in), (m, D, 1),
        # so that its output comes out component-major
        self._w = [torch.from_numpy(w) for w in self.weights[:-1]]
        self._b = [torch.from_numpy(b) for b in self.biases[:-1]]
        self._w_last = torch.from_numpy(np.ascontiguousarray(np.swapaxes(self.weights[-1], 1, 2)))
        self._b_last = torch.from_numpy(np.ascontiguousarray(np.swapaxes(self.biases[-1], 1, 2)))

    def buffers(self, N: int) -> list[np.ndarray]:
        """Preallocated layer outputs for N states per network: hidden (m, N, width) ..., output (m, D, N)."""
        return [np.empty((self.m, N, w), dtype=self.dtype) for w in self.hidden] + [
            np.empty((self.m, self.dim, N), dtype=self.dtype)
        ]

    def forward_components(self, zc: np.ndarray, bufs: list[np.ndarray]) -> np.ndarray:
        """f (m, D, N), m, for component-major float32 states ``zc`` (m, 2D, N) = [x; xdot] (object-centred m,
        m/s), into ``bufs`` (from :meth:`buffers`; the returned array is its last entry)."""
        h = torch.from_numpy(zc).transpose(1, 2)  # (m, N, 2D) view: the product reads it transposed
        for w, b, o in zip(self._w, self._b, bufs):
            out = torch.from_numpy(o)
            torch.bmm(h, w, out=out)
            self._act(out.add_(b))
            h = out
        f = torch.from_numpy(bufs[-1])
        torch.bmm(self._w_last, h.transpose(1, 2), out=f)
        f.add_(self._b_last)
        return bufs[-1]

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Forcing term f (m) for states z of shape (m, N, 2D)."""
        z = np.asarray(z)
        zc = np.ascontiguousarray(np.swapaxes(z, 1, 2), dtype=self.dtype)
        f = self.forward_components(zc, self.buffers(z.shape[1]))
        return np.ascontiguousarray(np.swapaxes(f, 1, 2), dtype=np.float64)
