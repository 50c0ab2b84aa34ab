"""Operator console: retraining the behaviour library in a child process, with progress, then switching."""

from __future__ import annotations

import queue

import pytest

from dmp_recognition.console.state import ConsoleState
from dmp_recognition.console.training import (
    QueueProgress,
    TrainingError,
    TrainingJob,
    TrainingSettings,
    select_trials,
)
from dmp_recognition.datasets.trials import write_trials
from dmp_recognition.testing.synthetic import synthetic_trials

EPOCHS = 40


@pytest.fixture(scope="module")
def trial_folder(tmp_path_factory):
    """Synthetic reaching trials (R/D/L x LO/RO, two per class), as recorded by the console (split train)."""
    folder = tmp_path_factory.mktemp("console_trials")
    ts = synthetic_trials(n_per_class=2, split="train")
    write_trials(folder, ts)
    return folder


def test_select_trials_errors(tmp_path):
    with pytest.raises(TrainingError, match="no trial manifest"):
        select_trials(tmp_path)
    ts = synthetic_trials(n_per_class=1, split="test")
    write_trials(tmp_path, ts)
    with pytest.raises(TrainingError, match="no labelled trials in split 'train'"):
        select_trials(tmp_path, "train")
    assert len(select_trials(tmp_path, "all")) == 6
    with pytest.raises(TrainingError):
        TrainingJob(tmp_path, tmp_path / "m", TrainingSettings()).start()  # checked before spawning


def test_training_cancel(trial_folder, tmp_path):
    state = ConsoleState()
    job = TrainingJob(trial_folder, tmp_path / "model", TrainingSettings(max_epochs=100_000), state=state).start()
    job.cancel()
    assert job.wait(10.0)
    assert job.outcome == "cancelled" and not (tmp_path / "model" / "weights.pt").exists()
    assert state.snapshot().training.phase == "cancelled"


def test_queue_progress_is_a_tqdm_stand_in():
    q = queue.Queue()
    bar = QueueProgress(q, total=10, disable=False, desc="x", unit="epoch", leave=False)
    for _ in range(10):
        bar.update(1)
    bar.close()
    msgs = [q.get_nowait() for _ in range(q.qsize())]
    assert msgs[0] == ("progress", 1, 10, "x") and msgs[-1] == ("progress", 10, 10, "x")


def test_real_stderr_gives_multiprocessing_a_descriptor(monkeypatch):
    """Inside textual, sys.stderr is a capture without a descriptor; starting a process needs a real one."""
    import sys

    from dmp_recognition.console.training import real_stderr

    class Capture:
        def write(self, text):
            return len(text)

        def fileno(self):
            return -1

    cap = Capture()
    monkeypatch.setattr(sys, "stderr", cap)
    with real_stderr():
        assert sys.stderr is sys.__stderr__ and sys.stderr.fileno() >= 0
    assert sys.stderr is cap


@pytest.mark.training
def test_retraining_writes_a_deployed_folder_like_train(trial_folder, tmp_path):
    """With enough demonstrations the console's retrain writes what ``train --data --out`` writes: a deployed
    folder (libraries, the configuration chosen on their validation split); its report reaches the console log."""
    from dmp_recognition.recognition.deployment import Deployment, is_deployment

    state = ConsoleState()
    settings = TrainingSettings(max_epochs=EPOCHS, hidden=[8], finetune_epochs=5, multistep_epochs=5, ensemble=2)
    job = TrainingJob(trial_folder, tmp_path / "model", settings, state=state).start()
    assert job.wait(240.0)
    assert job.outcome == "done", job.error
    assert is_deployment(job.model_path)
    dep = Deployment.load(job.model_path)  # every part checked
    assert sorted(dep.spec.data.behaviours) == ["D", "L", "R"] and dep.spec.data.train_trials == 12
    assert dep.spec.report["ensemble"] == {"members": 2, "init_seeds": [0, 1]}  # training.ensemble reaches train
    assert job.summary["configuration"] == dep.describe() and job.summary["trials"] == 12
    texts = [e.text for e in state.entries_since(0)]
    assert any("candidates on validation" in t for t in texts), texts
    assert any(dep.spec.deployed.mode in t for t in texts if t.startswith("training done"))


@pytest.mark.training
def test_retraining_with_too_few_demonstrations_writes_the_library_alone(tmp_path):
    """Two demonstrations per behaviour cannot hold out a validation split: the library alone (paper mode)."""
    from dmp_recognition.dmp.library import BehaviourLibrary
    from dmp_recognition.recognition.deployment import is_deployment

    folder = tmp_path / "few"
    write_trials(folder, synthetic_trials(n_per_class=1, split="train"))
    job = TrainingJob(folder, tmp_path / "model", TrainingSettings(max_epochs=EPOCHS, hidden=[8])).start()
    assert job.wait(120.0)
    assert job.outcome == "done", job.error
    assert not is_deployment(job.model_path) and BehaviourLibrary.load(job.model_path).dim_ == 3
    assert job.summary["configuration"] == "behaviour library (paper mode)"
