"""The recognizer's data path under hostile input: time jumps never extend a rollout, implausible frames never
start or decide an episode, and no decision carries a position outside the workspace (property tests)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmp_recognition.recognition.episodes import IDLE, OBSERVING
from dmp_recognition.recognition.rollout_policies import OpenLoopFromOnset, RolloutLimitError
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.ros.recognizer_pipeline import RecognizerPipeline
from dmp_recognition.testing import recognizer_testing as rt

MODEL = "test/data/model_reaching"
T0_US = 1_700_000_000_000_000
LO, RO = np.array([0.45, 0.17, 1.15]), np.array([0.45, -0.17, 1.15])
REST = np.array([0.1, -0.25, 0.95])
GENEROUS_S = 10.0  # a stalled pipeline took 71 s on one 1e4 s jump; a bounded one takes milliseconds


def pipeline(model, **sections) -> RecognizerPipeline:
    raw = {"model_path": MODEL}
    raw.update(sections)
    return RecognizerPipeline(load_params(raw), model, make_recognizer)


def encode(k: int, t: float, markers: dict) -> bytes:
    return rt.frame_message(k, T0_US + int(round(min(t, 1e9) * 1e6)), t, markers).encode()


@pytest.fixture(scope="module")
def stream(reaching_set):
    return rt.stream_frames(reaching_set.test[:4])


def into_episode(pipe, stream) -> int:
    """Feed ``stream`` until an episode is observing (undecided); returns the next frame index."""
    for k, f in enumerate(stream):
        out = pipe.process(encode(k, f.device_time, f.markers))
        if out.phase == OBSERVING and out.state is not None and out.state.frames >= 3:
            return k + 1
    raise AssertionError("no episode started")


def rollout_samples(pipe) -> int:
    pol = pipe.runner.recognizer.rollout_policy
    return pol.trajectories.shape[0]


# ---------------------------------------------------------------------------------------------------------------
# time jumps
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("jump", [1e4, 1e7])
@pytest.mark.parametrize("max_gap", [1.0, None])
def test_a_jump_forward_ends_the_episode_and_never_extends_the_rollout(reaching_model, stream, jump, max_gap):
    pipe = pipeline(reaching_model, upsilon=float("inf"), input={"max_frame_gap": max_gap})
    k = into_episode(pipe, stream)
    before = rollout_samples(pipe)
    f = stream[k]
    t = f.device_time + jump
    start = time.perf_counter()
    out = pipe.process(encode(k, t, f.markers))
    seconds = time.perf_counter() - start
    assert seconds < GENEROUS_S
    assert out.phase == IDLE and out.decision is None
    assert rollout_samples(pipe) == before  # not one sample simulated toward the far frame
    if max_gap is None:
        assert "end" in out.events  # the episode limit ended it
        assert pipe.counters.time_jumps == 0
    else:
        assert "time_jump" in out.events and out.ended_undecided
        assert pipe.counters.time_jumps == 1 and pipe.counters.episodes_ended_by_time_jump == 1
    # the stream goes on from the new time base and still decides
    pipe.set_threshold(1.9)
    later = [pipe.process(encode(10_000 + j, t + 1.0 + g.device_time, g.markers)) for j, g in enumerate(stream)]
    assert any(o.decision is not None for o in later)


def test_a_jump_while_idle_is_counted_and_restarts_the_motion_history(reaching_model, stream):
    pipe = pipeline(reaching_model)
    pipe.process(encode(0, 0.0, stream[0].markers))
    out = pipe.process(encode(1, 5e3, stream[0].markers))
    assert out.processed and "time_jump" in out.events and pipe.counters.time_jumps == 1
    assert pipe.counters.episodes_ended_by_time_jump == 0


def test_rollout_policy_refuses_frames_beyond_its_bound(reaching_model):
    pol = OpenLoopFromOnset(dt=1 / 30, horizon=1.0, max_duration=6.0)
    pol.start(reaching_model, 0.0, REST, np.zeros(3), np.vstack([LO, RO]))
    pol.positions_at(5.9)
    n = pol.trajectories.shape[0]
    assert n <= pol.max_samples
    for t in (6.5, 1e7, -1.0, math.inf):
        with pytest.raises(RolloutLimitError, match="outside the rollout"):
            pol.positions_at(t)
    assert pol.trajectories.shape[0] == n
    with pytest.raises(ValueError):
        OpenLoopFromOnset(horizon=1.0, max_duration=math.inf)


def test_rollout_simulated_in_short_chunks_equals_one_long_rollout(reaching_model):
    """The horizon only spreads the simulation over the episode: chunks of 1 or 6 samples give the samples of one
    4 s rollout bit for bit, up to the bound, and the same positions between samples."""
    goals = np.vstack([LO, RO])
    pols = []
    for horizon in (4.0, 0.2, 1 / 30):
        pol = OpenLoopFromOnset(dt=1 / 30, horizon=horizon, max_duration=6.0)
        pol.start(reaching_model, 0.0, REST, np.array([0.2, 0.1, 0.05]), goals)
        pols.append(pol)
    for t in np.arange(0.0, 5.95, 0.021):  # frames off the sample grid: interpolated
        ref = pols[0].positions_at(t)
        for pol in pols[1:]:
            np.testing.assert_array_equal(pol.positions_at(t), ref)
    n = min(p.trajectories.shape[0] for p in pols)
    assert n >= 178 and pols[2].trajectories.shape[0] <= 181  # the short chunks never ran far ahead
    for pol in pols[1:]:
        np.testing.assert_array_equal(pol.trajectories[:n], pols[0].trajectories[:n])


# ---------------------------------------------------------------------------------------------------------------
# plausibility gates
# ---------------------------------------------------------------------------------------------------------------
def ramp(pipe, target: np.ndarray, seconds: float = 1.0, rate: float = 30.0, objects=None, t0: float = 0.0):
    """Wrist from REST to ``target`` in ``seconds`` (a 'reach'), 1 s of rest before and after."""
    objects = {"LO": LO, "RO": RO} if objects is None else objects
    outs, k = [], 0
    n = int(seconds * rate)
    path = [REST] * int(rate) + [REST + (target - REST) * (i + 1) / n for i in range(n)] + [target] * int(rate)
    for k, p in enumerate(path):
        outs.append(pipe.process(encode(k, t0 + k / rate, {"wrist": p, **objects})))
    return outs


@pytest.mark.parametrize(
    "target, counter",
    [
        (np.array([1e9, 0.0, 1.0]), "outside_workspace"),
        (np.array([50.0, 0.0, 1.0]), "implausible_speed"),
    ],
)
def test_implausible_reaches_never_start_an_episode(reaching_model, target, counter):
    pipe = pipeline(reaching_model)
    outs = ramp(pipe, target)
    c = pipe.counters
    assert c.episodes == 0 and c.decisions == 0
    assert getattr(c, counter) > 0
    assert all(o.wrist is None or pipe.inside_workspace(o.wrist) for o in outs)
    # the same reach to a plausible target does start one (the gates are what stops the others)
    ok = pipeline(reaching_model)
    ramp(ok, LO + np.array([0.0, 0.0, 0.05]))
    assert ok.counters.episodes == 1


def test_objects_outside_the_workspace_are_never_held_and_never_decided_on(reaching_model, stream):
    far = {"LO": np.array([1e6, 0.0, 1.0]), "RO": np.array([0.0, 1e6, 1.0])}
    pipe = pipeline(reaching_model)
    outs = [pipe.process(encode(k, f.device_time, {"wrist": f.markers["wrist"], **far})) for k, f in enumerate(stream)]
    c = pipe.counters
    assert c.decisions == 0 and c.object_outside_workspace == 2 * len(stream)
    assert all(o.objects == {} for o in outs)
    # one object far away: decisions only ever name the plausible one, at its position
    pipe = pipeline(reaching_model)
    outs = [pipe.process(encode(k, f.device_time, {**f.markers, "RO": far["RO"]})) for k, f in enumerate(stream)]
    decided = [o.decision for o in outs if o.decision is not None]
    assert decided and all(d.object == "LO" and pipe.inside_workspace(d.object_position) for d in decided)


def test_rest_noise_stamped_at_5_khz_is_dropped(reaching_model):
    rng = np.random.default_rng(0)

    def feed(pipe):
        for k in range(5000):
            pipe.process(encode(k, k / 5000.0, {"wrist": REST + rng.normal(0.0, 0.001, 3), "LO": LO, "RO": RO}))
        return pipe.counters

    c = feed(pipeline(reaching_model))
    assert c.episodes == 0 and c.implausible_interval == 4999
    ungated = feed(pipeline(reaching_model, gates={"min_frame_interval": 0.0}))
    assert ungated.episodes > 0  # without the gate the noise fakes motion


def test_fast_streams_pass_the_frame_interval_gate_and_noise_at_5_khz_still_does_not(reaching_model):
    """The gate follows ~input/expected_rate_hz: a 300 Hz recording (one generated test trial per behaviour and
    object) is processed frame by frame and decided, as at 30 Hz; noise stamped at 5 kHz is still dropped."""
    from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching

    trials = generate_reaching(ReachingParameters(rate_hz=300.0), seed=2010).test[::10][:3]
    frames = rt.stream_frames(trials, rate_hz=300.0)
    seg = {"confirm_frames": 30, "velocity_window": 50}  # the 30 Hz time constants at 300 Hz
    pipe = pipeline(reaching_model, input={"expected_rate_hz": 300.0}, segmentation=seg)
    for k, f in enumerate(frames):
        pipe.process(encode(k, f.device_time, f.markers))
    c = pipe.counters
    assert c.implausible_interval == 0 and c.processed == len(frames)
    assert c.episodes >= len(trials) and c.decisions >= 2
    old_default = pipeline(reaching_model, gates={"min_frame_interval": 0.005})  # the former fixed default
    for k, f in enumerate(frames[:100]):
        old_default.process(encode(k, f.device_time, f.markers))
    assert old_default.counters.implausible_interval == 99  # dropped every frame of a 300 Hz stream but the first
    rng = np.random.default_rng(0)
    noisy = pipeline(reaching_model, input={"expected_rate_hz": 300.0})
    for k in range(2000):
        noisy.process(encode(k, k / 5000.0, {"wrist": REST + rng.normal(0.0, 0.001, 3), "LO": LO, "RO": RO}))
    assert noisy.counters.episodes == 0 and noisy.counters.implausible_interval > 1900


def test_a_frame_interval_floor_that_drops_the_expected_stream_is_refused():
    from dmp_recognition.ros.params import ParameterError

    with pytest.raises(ParameterError, match=r"gates/min_frame_interval.*0.005 s would drop every frame of the 300 Hz"):
        load_params({"model_path": MODEL, "input": {"expected_rate_hz": 300.0}, "gates": {"min_frame_interval": 0.005}})
    p = load_params({"model_path": MODEL, "input": {"expected_rate_hz": 1000.0}})
    assert p.gates.frame_interval_floor(p.input.expected_rate_hz) == pytest.approx(0.0005)
    assert load_params({"model_path": MODEL}).gates.frame_interval_floor(30.0) == 0.005


def test_acceleration_gate(reaching_model):
    pipe = pipeline(reaching_model, gates={"max_acceleration": 50.0})
    pipe.process(encode(0, 0.0, {"wrist": REST, "LO": LO, "RO": RO}))
    pipe.process(encode(1, 1 / 30, {"wrist": REST, "LO": LO, "RO": RO}))
    out = pipe.process(encode(2, 2 / 30, {"wrist": REST + [0.2, 0, 0], "LO": LO, "RO": RO}))  # 6 m/s in 33 ms
    assert out.wrist is None and pipe.counters.implausible_acceleration == 1
    assert pipe.counters.implausible_speed == 0


def test_workspace_is_configurable(reaching_model):
    pipe = pipeline(reaching_model, gates={"workspace_min": [0.0, 0.0, 0.0], "workspace_max": [1.0, 1.0, 2.0]})
    out = pipe.process(encode(0, 0.0, {"wrist": REST, "LO": LO, "RO": RO}))  # REST and RO have y < 0
    assert out.wrist is None and set(out.objects) == {"LO"}
    assert pipe.counters.outside_workspace == 1 and pipe.counters.object_outside_workspace == 1


# ---------------------------------------------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------------------------------------------
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e9, 50.0, -50.0, 1e-300, 0.0])
MUTATION = st.tuples(
    st.integers(0, 10_000),  # which frame
    st.sampled_from(["wrist", "LO", "RO", "time", "extra", "drop_wrist"]),
    st.one_of(BAD_NUMBERS, st.floats(allow_nan=True, allow_infinity=True, width=64)),
    st.integers(0, 2),  # which axis
)


@pytest.fixture(scope="module")
def shared_pipeline_inputs(reaching_model, reaching_set):
    return reaching_model, rt.stream_frames(reaching_set.test[:3])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(MUTATION, min_size=1, max_size=30))
def test_property_no_input_crashes_or_decides_outside_the_workspace(shared_pipeline_inputs, mutations):
    model, frames = shared_pipeline_inputs
    pipe = pipeline(model)
    bound = OpenLoopFromOnset(dt=1 / 30).max_samples
    by_frame: dict = {}
    for k, what, value, axis in mutations:
        by_frame.setdefault(k % len(frames), []).append((what, value, axis))
    for k, f in enumerate(frames):
        markers = {n: np.array(p, dtype=float) for n, p in f.markers.items()}
        t = f.device_time
        for what, value, axis in by_frame.get(k, []):
            if what == "time":
                t = t + value if math.isfinite(t + value) else value
            elif what == "extra":
                markers["intruder"] = np.full(3, value)
            elif what == "drop_wrist":
                markers.pop("wrist", None)
            else:
                markers[what][axis] = value
        msg = rt.frame_message(k, T0_US + k * 33_333, t, markers)
        out = pipe.process(msg.encode())
        assert out.frame is not None
        if out.wrist is not None:
            assert pipe.inside_workspace(out.wrist)
        assert all(pipe.inside_workspace(p) for p in out.objects.values())
        if out.decision is not None:
            assert pipe.inside_workspace(out.decision.object_position)
        pol = getattr(pipe.runner.recognizer, "rollout_policy", None)
        if getattr(pol, "_flat", None) is not None:
            assert pol.trajectories.shape[0] <= bound
    assert pipe.counters.internal_errors == 0


COORD = st.floats(allow_nan=True, allow_infinity=True, width=64)
OUTSIDE = st.tuples(COORD, COORD, COORD).filter(
    lambda p: not all(math.isfinite(v) for v in p)
    or not (-1.0 <= p[0] <= 2.0 and -1.5 <= p[1] <= 1.5 and 0.0 <= p[2] <= 2.5)
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.lists(OUTSIDE, min_size=5, max_size=120), dts=st.lists(st.floats(1e-5, 0.5), min_size=1, max_size=8))
def test_property_a_wrist_outside_the_workspace_never_starts_an_episode(reaching_model, path, dts):
    pipe = pipeline(reaching_model)
    t = 0.0
    for k, p in enumerate(path):
        t += dts[k % len(dts)]
        out = pipe.process(encode(k, t, {"wrist": np.array(p), "LO": LO, "RO": RO}))
        assert out.wrist is None and out.phase == IDLE and out.decision is None
    c = pipe.counters
    assert c.episodes == 0 and c.decisions == 0
    # every processed frame's wrist was refused: outside the box, or not finite (sent as not visible)
    assert c.outside_workspace + c.wrist_occluded + c.nan_positions == c.processed
