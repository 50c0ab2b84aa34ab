"""Modified DMP: eq. (1), eq. (5), the batched RK4 rollout and learning by demonstration."""

import math

import numpy as np
import pytest

from dmp_recognition.dmp.dynamics import DEFAULT_D, DEFAULT_K, dmp_acceleration, forcing_targets
from dmp_recognition.dmp.library import BehaviourLibrary, Demonstration
from dmp_recognition.dmp.rollout import rollout
from dmp_recognition.preprocessing import differentiate, trim_by_speed


def zero_forcing(z):
    return np.zeros(z.shape[:-1] + (z.shape[-1] // 2,))


def test_defaults_are_critically_damped():
    assert DEFAULT_K == 10.0
    assert DEFAULT_D == pytest.approx(2 * math.sqrt(10))


def test_zero_forcing_converges_critically_damped_to_the_object():
    x0 = np.array([[[0.3, -0.2, 0.1]]])
    v0 = np.zeros_like(x0)
    dt, steps = 1 / 30, 300
    xs, vs = rollout(zero_forcing, x0, v0, steps, dt)
    t = np.arange(steps + 1) * dt
    w = math.sqrt(DEFAULT_K)
    analytic = x0[0, 0] * ((1 + w * t) * np.exp(-w * t))[:, None]  # critically damped, v0 = 0
    assert np.max(np.abs(xs[:, 0, 0] - analytic)) < 1e-6
    # no overshoot: every coordinate keeps its sign and shrinks monotonically towards the goal (origin)
    assert np.all(np.sign(xs[:, 0, 0]) == np.sign(x0[0, 0]))
    assert np.all(np.diff(np.abs(xs[:, 0, 0]), axis=0) <= 1e-12)
    assert np.linalg.norm(xs[-1, 0, 0]) < 1e-4 and np.linalg.norm(vs[-1, 0, 0]) < 1e-3


def test_forcing_targets_invert_equation_1():
    rng = np.random.default_rng(0)
    x, v, a = rng.normal(size=(3, 50, 3))
    f = forcing_targets(x, v, a)
    np.testing.assert_allclose(dmp_acceleration(x, v, f), a, atol=1e-12)


def test_rollout_is_vectorised_over_hypotheses():
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=(3, 4, 2))
    v0 = rng.normal(size=(3, 4, 2))
    batch, _ = rollout(zero_forcing, x0, v0, 20, 0.03)
    single, _ = rollout(zero_forcing, x0[1:2, 2:3], v0[1:2, 2:3], 20, 0.03)
    np.testing.assert_allclose(batch[:, 1, 2], single[:, 0, 0], atol=1e-14)


def test_rollout_rejects_bad_shapes():
    with pytest.raises(ValueError):
        rollout(zero_forcing, np.zeros((2, 3)), np.zeros((2, 3)), 5, 0.03)


def synthetic_demos(n=8, seed=0):
    """2-D curved reaches to a goal, minimum-jerk timing, rests at both ends (known ground truth)."""
    rng = np.random.default_rng(seed)
    demos = []
    for k in range(n):
        goal = rng.normal(0, 0.05, 2) + (np.array([0.4, 0.0]) if k % 2 else np.array([0.4, 0.3]))
        start = goal + np.array([-0.4, -0.1]) + rng.normal(0, 0.01, 2)
        t = np.arange(0, 2.0, 1 / 30)
        tau = np.clip((t - 0.4) / 1.2, 0, 1)
        u = tau**3 * (10 - 15 * tau + 6 * tau**2)
        bump = 64 * (u * (1 - u)) ** 3
        x = start + (goal - start) * u[:, None] + np.array([0.0, 0.12])[None] * bump[:, None]
        demos.append(Demonstration(t, x, goal, "curve"))
    return demos


@pytest.mark.training
def test_learned_behaviour_reproduces_its_demonstrations():
    demos = synthetic_demos()
    lib = BehaviourLibrary(max_epochs=1500, patience=200, progress=False).fit(demos)
    errs = []
    for d in demos:
        xs, v, _ = differentiate(d.t, d.x)
        s, e = trim_by_speed(d.t, d.x)
        sim = lib.simulate(xs[s], v[s], d.goal[None], e - s - 1, 1 / 30)[:, 0, 0]
        errs.append(np.linalg.norm(sim - xs[s:e], axis=1).mean())
    # stated tolerance: mean distance to the demonstration below 2 cm on a 45 cm reach
    assert np.median(errs) < 0.02, errs


@pytest.mark.training
def test_trajectory_finetuning_does_not_worsen_rollouts():
    demos = synthetic_demos(6, seed=3)
    lib = BehaviourLibrary(max_epochs=300, patience=50, rollout_epochs=30, progress=False).fit(demos)
    rep = lib.training_report_["behaviours"]["curve"]
    assert rep["rollout_val_rms_m"] <= rep["rollout_val_rms_m_before"] + 1e-9


@pytest.mark.parametrize(
    "demos,match",
    [
        ([], "no demonstrations"),
        ([Demonstration(np.zeros(0), np.zeros((0, 3)), np.zeros(3), "a")], "empty"),
        ([Demonstration(np.arange(10) / 30, np.zeros((9, 3)), np.zeros(3), "a")], "do not match"),
        ([Demonstration(np.arange(40) / 30, np.zeros((40, 3)), np.array([np.nan, 0, 0]), "a")], "NaN"),
        ([Demonstration(np.arange(40) / 30, np.zeros((40, 3)), np.zeros(2), "a")], "goal must have shape"),
        ([Demonstration(np.arange(40) / 30, np.zeros((40, 3)), np.zeros(3), "a")], "never exceeds"),
        (
            [
                Demonstration(np.arange(40) / 30, np.zeros((40, 3)), np.zeros(3), "a"),
                Demonstration(np.arange(40) / 30, np.zeros((40, 2)), np.zeros(2), "b"),
            ],
            "one dimension",
        ),
    ],
)
def test_bad_demonstrations_are_reported(demos, match):
    from dmp_recognition.dmp.library import DemonstrationError

    with pytest.raises(DemonstrationError, match=match):
        BehaviourLibrary(progress=False, max_epochs=10).fit(demos)


def test_unfitted_library_is_reported():
    with pytest.raises(RuntimeError, match="not fitted"):
        BehaviourLibrary().simulate(np.zeros(3), np.zeros(3), np.zeros((1, 3)), 5, 0.03)
