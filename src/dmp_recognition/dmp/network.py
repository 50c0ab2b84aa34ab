"""The learned forcing term f(z; w): one feed-forward torch network per behaviour (paper section 3.3).

Training uses torch modules; online rollouts use :class:`StackedForcing`, the same networks' weights stacked over
behaviours (float32) and evaluated with batched matrix products on preallocated buffers (torch's from
``TORCH_MIN_STATES`` states per network, numpy's below), so all m behaviours x n objects are evaluated in one call
without per-module overhead. The torch path evaluates tanh hidden layers in their logistic form
(:func:`logistic_form`: the same function, and the logistic function costs torch half of what its tanh does on
CPUs where tanh is not vectorised). The products use torch's intra-op threads (``OMP_NUM_THREADS``): on a shared
machine one thread is fastest, as the recognizer node sets.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

# activation: (torch module, in place on a tensor, in place on a numpy array)
ACTIVATIONS = {
    "tanh": (nn.Tanh, torch.Tensor.tanh_, lambda a: np.tanh(a, out=a)),
    "relu": (nn.ReLU, torch.Tensor.relu_, lambda a: np.maximum(a, 0.0, out=a)),
}
TORCH_MIN_STATES = 16  # states per network from which StackedForcing evaluates with torch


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
    With ``members`` K > 1 each network is an ensemble folded by :func:`dmp_recognition.dmp.ensemble.fold_networks`
    (block-diagonal hidden layers); it is evaluated member by member, m K small networks in the same batched
    products with the members' outputs summed (K x one member's multiply-adds instead of the dense folded
    network's K^2 in its block-diagonal layers). A network whose off-diagonal blocks are not all zero (e.g. an
    ensemble trained further) is evaluated densely.
    The layers are evaluated in ``dtype`` (default float32: 4-5x faster batched matrix products and tanh
    than float64; the forcing term is ~0.1-1 m, so float32's 1e-7 relative precision is ~1e-8 m); inputs
    and outputs are float64. The evaluation itself is :meth:`forward_components` on states written
    component-major (m, 2D, N), which the rollout steppers call on their own preallocated buffers
    (:meth:`buffers`): the same operations on the same shapes, so both give bit-identical results.
    """

    def __init__(self, networks: list, dtype=np.float32, members: int = 1) -> None:
        if not networks:
            raise ValueError("need at least one network")
        self.members = 1
        if members > 1 and all(is_block_diagonal(n, members) for n in networks):
            networks = [part for n in networks for part in unfold_network(n, members)]
            self.members = int(members)
        shapes = {(n.dim, n.hidden, n.activation) for n in networks}
        if len(shapes) != 1:
            raise ValueError(f"networks must share dim, hidden widths and activation, got {shapes}")
        self.dim, self.hidden, activation = shapes.pop()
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
        # the torch path evaluates tanh layers as logistic ones (:func:`logistic_form`, folded in float64)
        t_weights, t_biases, self._act = self.weights, self.biases, ACTIVATIONS[activation][1]
        if activation == "tanh" and len(self.weights) > 1:
            t_weights, t_biases = logistic_form(self.weights, self.biases)
            self._act = torch.Tensor.sigmoid_
        self.weights = [np.ascontiguousarray(w, dtype=dtype) for w in self.weights]
        self.biases = [np.ascontiguousarray(b, dtype=dtype) for b in self.biases]
        self.dtype = dtype
        self.m = len(networks)
        # the evaluated layers: the first takes [x, xdot, 1] (its bias is its last input row), the others
        # (m, in, out) with biases (m, 1, out); the torch path takes its last layer transposed, (m, D, in) and
        # (m, D, 1), so that its output comes out component-major
        self._np_w, self._np_b = _evaluated_layers(self.weights, self.biases)
        t_w, t_b = _evaluated_layers(
            [np.ascontiguousarray(w, dtype=dtype) for w in t_weights],
            [np.ascontiguousarray(b, dtype=dtype) for b in t_biases],
        )
        self._t_w = [torch.from_numpy(w) for w in t_w[:-1]]
        self._t_b = [None if b is None else torch.from_numpy(b) for b in t_b[:-1]]
        self._t_w.append(torch.from_numpy(np.ascontiguousarray(np.swapaxes(t_w[-1], 1, 2))))
        b_last = t_b[-1]
        self._t_b.append(None if b_last is None else torch.from_numpy(np.ascontiguousarray(np.swapaxes(b_last, 1, 2))))
        self._act_np = ACTIVATIONS[activation][2]

    def buffers(self, N: int) -> LayerBuffers:
        """Preallocated float32 buffers for N states per network (see :class:`LayerBuffers`)."""
        if self.members > 1:  # the caller's (m, 2D, N) input and (m, D, N) output around the members' buffers
            inner = self._member_buffers(N)
            m, d = self.m // self.members, self.dim
            bufs = LayerBuffers([], [], np.empty((m, 2 * d, N), self.dtype), np.empty((m, d, N), self.dtype))
            bufs.members = inner
            return bufs
        return self._member_buffers(N)

    def _member_buffers(self, N: int) -> LayerBuffers:
        m, d = self.m, self.dim
        hidden = [np.empty((m, N, w), dtype=self.dtype) for w in self.hidden]
        if N < TORCH_MIN_STATES:  # numpy products, state-major input (m, N, 2D + 1) and output (m, N, D)
            zin, out = np.empty((m, N, 2 * d + 1), dtype=self.dtype), np.empty((m, N, d), dtype=self.dtype)
            zin[..., -1] = 1.0
            return LayerBuffers([zin] + hidden + [out], [], zin.transpose(0, 2, 1)[:, :-1], out.transpose(0, 2, 1))
        zin, out = np.empty((m, 2 * d + 1, N), dtype=self.dtype), np.empty((m, d, N), dtype=self.dtype)
        zin[:, -1] = 1.0
        arrays = [zin] + hidden + [out]
        return LayerBuffers(arrays, [torch.from_numpy(a) for a in arrays], zin[:, :-1], out)

    def forward_components(self, bufs: LayerBuffers) -> np.ndarray:
        """f (m, D, N), m, for the states [x; xdot] (object-centred m, m/s) written into ``bufs.input`` (m, 2D, N),
        with ``bufs`` from :meth:`buffers`; the result is the view ``bufs.output``.

        Batched torch products and logistic layers from ``TORCH_MIN_STATES`` states per network (on component-major
        buffers; on the 2-core test machine numpy's batched 32 x 32 products and its tanh already cost 2x torch's
        at 18 states), numpy's below (fewer microseconds of per-call overhead)."""
        if bufs.members is not None:  # every member reads its behaviour's states; the members' outputs are summed
            inner, k = bufs.members, self.members
            for j in range(k):
                inner.input[j::k] = bufs.input
            out = self._forward_members(inner)
            np.sum(out.reshape((out.shape[0] // k, k) + out.shape[1:]), axis=1, out=bufs.output)
            return bufs.output
        return self._forward_members(bufs)

    def _forward_members(self, bufs: LayerBuffers) -> np.ndarray:
        if not bufs.tensors:
            self._numpy_layers(bufs.arrays[0], bufs.arrays[1:])
            return bufs.output
        t = bufs.tensors
        ht = bufs.transposed[0]  # (m, N, 2D + 1) view: the product reads it transposed
        for wt, bt, out_t in zip(self._t_w[:-1], self._t_b, t[1:-1]):
            torch.bmm(ht, wt, out=out_t)
            if bt is not None:
                out_t.add_(bt)
            self._act(out_t)
            ht = out_t
        torch.bmm(self._t_w[-1], bufs.transposed[1] if len(t) > 2 else t[0], out=t[-1])
        bt = self._t_b[-1]
        if bt is not None:
            t[-1].add_(bt)
        return bufs.output

    def _numpy_layers(self, h: np.ndarray, outs: list) -> np.ndarray:
        """The layers on state-major inputs ``h`` (m, N, 2D + 1) with numpy products, into ``outs`` (arrays or
        None: new arrays); the output (m, N, D)."""
        last = len(self._np_w) - 1
        for k, (w, b, out) in enumerate(zip(self._np_w, self._np_b, outs)):
            h = np.matmul(h, w, out=out)
            if b is not None:
                h += b
            if k < last:
                self._act_np(h)
        return h

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Forcing term f (m) for states z of shape (m, N, 2D)."""
        z = np.asarray(z)
        k = self.members
        f = self._call_members(np.repeat(z, k, axis=0) if k > 1 else z)  # float32, (m k, N, D)
        if k > 1:  # the members' outputs summed in float32, as forward_components
            f = np.sum(f.reshape((f.shape[0] // k, k) + f.shape[1:]), axis=1)
        return np.ascontiguousarray(f, dtype=np.float64)

    def _call_members(self, z: np.ndarray) -> np.ndarray:
        if z.shape[1] < TORCH_MIN_STATES:  # as forward_components, without the buffers (fewer microseconds)
            h = np.empty(z.shape[:2] + (z.shape[2] + 1,), dtype=self.dtype)
            h[..., :-1] = z  # float64 -> float32
            h[..., -1] = 1.0
            return self._numpy_layers(h, [None] * len(self._np_w))
        bufs = self._member_buffers(z.shape[1])
        bufs.input[...] = np.swapaxes(z, 1, 2)  # float64 -> float32
        return np.swapaxes(self._forward_members(bufs), 1, 2)


def _evaluated_layers(weights: list, biases: list) -> tuple[list, list]:
    """The layers as evaluated: the first with its bias as the last row of its weights (it takes [z, 1]), the
    others (m, in, out) with biases (m, 1, out)."""
    w_first = np.concatenate([weights[0], biases[0]], axis=1)  # (m, 2D + 1, out)
    return [w_first] + list(weights[1:]), [None] + list(biases[1:])


def logistic_form(weights: list, biases: list) -> tuple[list, list]:
    """Weights and biases (m, in, out) and (m, 1, out) of the same network with every tanh hidden layer written
    as a logistic one: with tanh(a) = 2 sigma(2 a) - 1, each hidden output h = 2 s - 1 where s = sigma(2 a),
    so a layer reading h reads s through 2 W and the bias b - W 1, and a hidden layer's own pre-activation is
    doubled. The same function in exact arithmetic; the logistic function is the cheaper one (torch evaluates
    tanh per element without vector instructions on some CPUs, 2-3x the cost of its logistic function)."""
    last = len(weights) - 1
    out_w, out_b = [], []
    for k, (w, b) in enumerate(zip(weights, biases)):
        w, b = np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)
        if k > 0:  # reads s = (h + 1) / 2 of the layer before
            w, b = 2.0 * w, b - w.sum(axis=1, keepdims=True)
        if k < last:  # its own tanh becomes sigma of twice the pre-activation
            w, b = 2.0 * w, 2.0 * b
        out_w.append(w)
        out_b.append(b)
    return out_w, out_b


class LayerBuffers:
    """Layer buffers of :meth:`StackedForcing.forward_components` for N states per network: ``arrays`` (float32
    numpy: the input with a last component of 1, the hidden layers' outputs (m, N, width), the output), ``tensors``
    (torch views of them when the torch products are used: input and output are then component-major, else
    state-major), ``input`` the view (m, 2D, N) to write the states into and ``output`` the view (m, D, N) of the
    result."""

    def __init__(self, arrays: list[np.ndarray], tensors: list, input: np.ndarray, output: np.ndarray) -> None:
        self.arrays, self.tensors, self.input, self.output = arrays, tensors, input, output
        self.members: LayerBuffers | None = None  # the members' buffers of an ensemble (StackedForcing members > 1)
        # transposed views the torch products read: the input, and the last hidden layer's output
        self.transposed = [tensors[0].transpose(1, 2), tensors[-2].transpose(1, 2)] if tensors else []


def is_block_diagonal(net: ForcingNetwork, members: int) -> bool:
    """Whether ``net`` is ``members`` networks side by side (:func:`dmp_recognition.dmp.ensemble.fold_networks`):
    identity standardisation and every hidden-to-hidden weight zero outside the members' diagonal blocks."""
    if not net.hidden or any(w % members for w in net.hidden):
        return False
    standardisation = ((net.in_mean, 0.0), (net.in_std, 1.0), (net.out_mean, 0.0), (net.out_std, 1.0))
    if not all(bool(torch.all(t == v)) for t, v in standardisation):
        return False
    linears = [m for m in net.net if isinstance(m, nn.Linear)]
    for layer, w_in, w_out in zip(linears[1:-1], net.hidden[:-1], net.hidden[1:]):
        mask = torch.ones_like(layer.weight, dtype=torch.bool)
        a, b = w_out // members, w_in // members
        for i in range(members):
            mask[i * a : (i + 1) * a, i * b : (i + 1) * b] = False
        if torch.any(layer.weight[mask] != 0):
            return False
    return True


def unfold_network(net: ForcingNetwork, members: int) -> list[ForcingNetwork]:
    """The ``members`` networks of a block-diagonal ``net`` (:func:`is_block_diagonal`), each with its block of
    every layer and 1 / ``members`` of the output bias: their outputs sum to ``net``'s."""
    widths = [w // members for w in net.hidden]
    linears = [m for m in net.net if isinstance(m, nn.Linear)]
    out = []
    with torch.no_grad():
        for i in range(members):
            part = ForcingNetwork(net.dim, tuple(widths), net.activation)
            own = [m for m in part.net if isinstance(m, nn.Linear)]
            rows = [slice(i * w, (i + 1) * w) for w in widths]
            own[0].weight.copy_(linears[0].weight[rows[0]])
            own[0].bias.copy_(linears[0].bias[rows[0]])
            for j in range(1, len(widths)):
                own[j].weight.copy_(linears[j].weight[rows[j], rows[j - 1]])
                own[j].bias.copy_(linears[j].bias[rows[j]])
            own[-1].weight.copy_(linears[-1].weight[:, rows[-1]])
            own[-1].bias.copy_(linears[-1].bias / members)
            out.append(part.eval())
    return out
