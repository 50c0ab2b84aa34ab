"""The optimised per-frame path of the extended modes computes what the straightforward code computes.

- :class:`FusedStepper` (preallocated, in place, joint state) equals :func:`tempo.rk4_step` /
  :func:`tempo.midpoint_step` on :class:`StackedForcing` bit for bit;
- :class:`CausalVelocity` (closed-form normal equations) equals the preprocessing estimator (SVD least squares)
  to 1e-10 relative;
- whole trials through the optimised recognizer give the same score histories (1e-9 relative), fit statistics
  and decisions as the pre-optimisation code path (the loop of ``rk4_step`` calls and the lstsq velocity).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition import preprocessing as pp
from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.evaluation.comparison import mode_records
from dmp_recognition.recognition.error_models import EuclideanError
from dmp_recognition.recognition.extended import CausalVelocity, ExtendedRecognizer
from dmp_recognition.recognition.likelihood import CalibratedError, ResidualNoiseModel
from dmp_recognition.recognition.reanchored import FusedStepper, ReanchoredRollout
from dmp_recognition.recognition.tempo import midpoint_step, rk4_step

MODEL = Path(__file__).parent / "data" / "model_reaching"


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(MODEL)


@pytest.mark.parametrize("integrator,reference", [("rk4", rk4_step), ("midpoint", midpoint_step)])
def test_fused_stepper_is_bit_identical(lib, integrator, reference):
    rng = np.random.default_rng(0)
    m, N, dim = 3, 14, 3
    x = rng.normal(0, 0.2, (m, N, dim))
    u = rng.normal(0, 0.4, (m, N, dim))
    h = np.linspace(0.7, 1.4, N)[None, :, None] / 30.0  # a tempo grid: one step per state
    st = FusedStepper(lib.stacked, m, N, dim, h, lib.K, lib.D, integrator)
    y = np.concatenate([x, u], axis=-1)
    xr, ur = x, u
    for _ in range(5):
        st.step(y)
        xr, ur = reference(lib.stacked, xr, ur, h, lib.K, lib.D)
        np.testing.assert_array_equal(y[..., :dim], xr)
        np.testing.assert_array_equal(y[..., dim:], ur)


def test_causal_velocity_matches_least_squares():
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(100):
        fast, ref = CausalVelocity(), pp.CausalVelocityEstimator()
        t = 3.0 + np.cumsum(rng.choice([1 / 30, 1 / 30, 2 / 30, 4 / 30], 12) + rng.normal(0, 1e-4, 12))
        for k in range(12):
            x = rng.normal(0, 0.3, 3) + 0.5 * t[k]
            if rng.random() < 0.15:
                x[1] = np.nan  # occluded frame: ignored by both
            fast.push(t[k], x)
            ref.push(t[k], x)
            a, b = fast.velocity(), ref.velocity()
            assert (a is None) == (b is None)
            if a is not None:
                worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    assert worst < 1e-10


class ReferenceRollout(ReanchoredRollout):
    """The pre-optimisation pipeline step: a loop of ``rk4_step`` / ``midpoint_step`` calls on copies."""

    def _advance(self, steps):
        m, H, n, S, dim2 = self._y.shape
        dim = dim2 // 2
        if steps <= 0 or self._age.max() < 0:
            return
        if steps > H:
            self._age[:] = -1
            return
        x = np.ascontiguousarray(self._x).reshape(m, H * n * S, dim)
        u = np.ascontiguousarray(self._u).reshape(m, H * n * S, dim)
        for _ in range(steps):
            x, u = self._step(self.forcing, x, u, self._h, self.library.K, self.library.D)
            self._age[self._age >= 0] += 1
            self._age[self._age > H] = -1
        self._y[..., :dim] = x.reshape(m, H, n, S, dim)
        self._y[..., dim:] = u.reshape(m, H, n, S, dim)


class ReferenceRecognizer(ExtendedRecognizer):
    """The pre-optimisation velocity estimate (SVD least squares of the preprocessing module)."""

    def start(self, t0, hand_position, objects, hand_velocity):
        state = super().start(t0, hand_position, objects, hand_velocity)
        self._velocity = pp.CausalVelocityEstimator()
        self._velocity.push(t0, np.asarray(hand_position, float))
        return state


def noise(lib, H, bins):
    rng = np.random.default_rng(H)
    var = (0.004 * (1 + np.arange(H))[None, :, None] * (1 + rng.random((len(lib.behaviours_), H, bins)))) ** 2
    return ResidualNoiseModel(
        behaviours=list(lib.behaviours_),
        var=var,
        counts=np.ones_like(var),
        dim=3,
        temperature=0.05,
        policy={"horizon": H},
    )


def test_trials_identical_before_and_after(lib):
    p = ReachingParameters(repetitions=2, dropout_max=6)
    trials = generate_reaching(p, seed=7).test[:5]
    configs = [
        (dict(horizon=3), EuclideanError, {}),
        (dict(horizon=5, tempos=(0.8, 1.0, 1.25)), lambda: CalibratedError(noise(lib, 5, 3)), {}),
        (
            dict(horizon=4, integrator="midpoint"),
            lambda: CalibratedError(noise(lib, 4, 1)),
            {"reject_threshold": 3.0, "threshold": 19.0},
        ),
    ]
    for pol_kw, err, kw in configs:
        recs = []
        for rec_cls, pol_cls in ((ExtendedRecognizer, ReanchoredRollout), (ReferenceRecognizer, ReferenceRollout)):
            rec = rec_cls(
                lib,
                threshold=kw.get("threshold", math.inf),
                rollout_policy=pol_cls(**pol_kw),
                error_model=err(),
                reject_threshold=kw.get("reject_threshold", math.inf),
            )
            recs.append(mode_records(rec, trials))
        for new, old in zip(*recs):
            np.testing.assert_allclose(new.errors, old.errors, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(new.fit, old.fit, rtol=1e-9, atol=1e-12)
            for th in (1.05, 1.9, 19.0):
                assert new.decision(th) == old.decision(th)
