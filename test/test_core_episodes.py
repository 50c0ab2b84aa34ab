"""Online episode logic: causal onset / rest detection and one decision per episode."""

import numpy as np
import pytest

from dmp_recognition.recognition import FrameOrderError, OnlineRecognizer
from dmp_recognition.recognition.episodes import DECIDED, IDLE, EpisodeRunner, MotionSegmenter


def test_segmenter_finds_onset_and_rest_of_a_generated_trial(reaching_set):
    for tr in reaching_set.test[:20]:
        seg = MotionSegmenter()
        events = [(e.kind, e.t) for t, x in zip(tr.t, tr.hand) for e in seg.push(t, x)]
        onsets = [t for k, t in events if k == "onset"]
        ends = [t for k, t in events if k == "end"]
        start, stop = tr.meta["motion_start_time"], tr.meta["motion_end_time"]
        assert onsets and start - 0.05 <= onsets[0] <= start + 0.35, (tr.trial_id, events)
        assert ends and stop - 0.5 <= ends[0] <= stop + 1.0, (tr.trial_id, events)


def test_end_event_carries_the_mean_rest_position(reaching_set):
    """The rest check compares where the hand came to rest: the mean over the rest frames, close to the last
    trimmed frame the offline evaluation uses (the generator's rest has 1 mm tremor)."""
    from dmp_recognition.recognition.rest_check import trial_rest

    for tr in reaching_set.test[:10]:
        seg = MotionSegmenter()
        seen, end = [], None
        for t, x in zip(tr.t, tr.hand):
            evs = seg.push(t, x)
            if np.all(np.isfinite(x)):
                seen.append((t, seg.speed, x))
            end = next((e for e in evs if e.kind == "end"), end)
            if end is not None:
                break
        assert end is not None and end.position is not None, tr.trial_id
        # the frames of the rest window: speed at or below the threshold since the rest began
        rest = []
        for _t, speed, x in reversed(seen):
            if speed > seg.speed_threshold:
                break
            rest.append(x)
        np.testing.assert_allclose(end.position, np.mean(rest, axis=0), atol=1e-12)
        assert np.linalg.norm(end.position - trial_rest(tr)[0]) < 0.01, tr.trial_id


def test_single_spike_is_not_an_onset():
    seg = MotionSegmenter(confirm_frames=3)
    t = np.arange(0, 2, 1 / 30)
    x = np.zeros((t.size, 3))
    x[30] = [0.01, 0, 0]  # one 1-cm reflection
    assert [e for tt, xx in zip(t, x) for e in seg.push(tt, xx)] == []


def test_segmenter_rejects_older_frames():
    seg = MotionSegmenter()
    seg.push(1.0, np.zeros(3))
    with pytest.raises(FrameOrderError):
        seg.push(0.5, np.zeros(3))


def test_runner_decides_once_per_episode_and_resets(reaching_model, reaching_set):
    tr = reaching_set.test[0]
    run = EpisodeRunner(OnlineRecognizer(reaching_model, threshold=1.9))
    objects = {k: tr.object_position(k) for k in tr.objects}
    decisions, phases = [], []
    for t, x in zip(tr.t, tr.hand):
        u = run.push(t, x, objects)
        phases.append(u.phase)
        if u.new_decision is not None:
            decisions.append(u.new_decision)
    assert len(decisions) == 1 and DECIDED in phases and phases[0] == IDLE and phases[-1] == IDLE
    # the same motion replayed after a reset opens a second episode with its own decision
    run.reset()
    for t, x in zip(tr.t + 10, tr.hand):
        u = run.push(t, x, objects)
    assert u.episode == 2


def test_a_frame_beyond_the_episode_limit_ends_it_without_reaching_the_recognizer(reaching_model, reaching_set):
    tr = next(t for t in reaching_set.test if np.isfinite(t.hand).all())
    rec = OnlineRecognizer(reaching_model, threshold=float("inf"))
    run = EpisodeRunner(rec, max_episode_duration=5.0)
    objects = {k: tr.object_position(k) for k in tr.objects}
    k = 0
    while run.phase == IDLE:
        run.push(tr.t[k], tr.hand[k], objects)
        k += 1
    frames = rec._frames
    samples = rec.rollout_policy.trajectories.shape[0]
    u = run.push(tr.t[k] + 1e7, tr.hand[k], objects)  # a corrupt time stamp far in the future
    assert u.phase == IDLE and [ev.reason for ev in u.events if ev.kind == "end"] == ["max_duration"]
    assert rec._frames == frames and rec.rollout_policy.trajectories.shape[0] == samples
    assert u.final_state is not None and u.final_state.decision is None
