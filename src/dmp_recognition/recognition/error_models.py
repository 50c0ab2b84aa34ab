"""Error models: how a predicted and an observed position turn into an error increment.

Interface (replaceable part of the recognizer): :meth:`ErrorModel.bind` is called once per episode with the
hypothesis labels; :meth:`ErrorModel.cost` returns the per-hypothesis increment for one frame. The
recognizer sums increments (paper equation 6). Paper mode is :class:`EuclideanError`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class ErrorModel:
    """Base class: per-frame error increment of every hypothesis."""

    name = "base"

    def bind(self, labels: Sequence[tuple[str, str]]) -> None:
        """Called at episode start with the (behaviour, object) label of each hypothesis."""
        self.labels = list(labels)

    def cost(self, predicted: np.ndarray, observed: np.ndarray, lead_frames: np.ndarray | int) -> np.ndarray:
        """Error increments, shape (H,).

        Parameters
        ----------
        predicted : array, shape (H, D)
            Predicted positions of the hypotheses for this frame, metres.
        observed : array, shape (D,)
            Observed position, metres.
        lead_frames : int or array of int, shape (H,)
            How many frames ahead the prediction was made (paper mode: frames since onset).
        """
        raise NotImplementedError


class EuclideanError(ErrorModel):
    """Paper equation (6): the increment is the Euclidean distance ||x_o(t) - x_ij(t)||, metres."""

    name = "euclidean"

    def cost(self, predicted: np.ndarray, observed: np.ndarray, lead_frames=0) -> np.ndarray:
        d = predicted - observed
        return np.sqrt(np.einsum("hd,hd->h", d, d))
