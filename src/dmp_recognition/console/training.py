"""Retraining from a trial folder in a background process, with progress: a deployed model folder, as ``train``.

:class:`TrainingJob` starts :func:`train_worker` in a separate process (``spawn``: no fork of a process that
runs rospy and LCM threads; training competes with neither the UI nor the GIL, and it can be cancelled). The
worker reads the trials (:func:`~dmp_recognition.datasets.trials.read_trials`) and writes what
``python -m dmp_recognition.cli.train --data FOLDER --out MODEL`` writes: a deployed model folder
(:func:`dmp_recognition.recognition.deployment.train_deployment`: the libraries, the configuration chosen on their
validation split and its model files), or, with too few demonstrations to hold out a validation split or with
``training.deploy: false``, the behaviour library alone. Progress is the library's own progress bar (epochs over
all behaviours): in the worker, the ``tqdm`` the library module uses is replaced by :class:`QueueProgress`, which
sends ``(done, total)`` to the console through a queue; the deployment's report lines go to the console's log.
The worker's stdout and stderr go to ``<model folder>.log`` (the terminal belongs to the UI).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue as queue_mod
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from multiprocessing.queues import Queue as MPQueue

PROGRESS_PERIOD_S = 0.2  # shortest interval between progress messages from the worker
POLL_S = 0.1  # queue poll of the parent's reader thread
JOIN_S = 2.0  # wait for the worker to exit after its last message


class TrainingError(RuntimeError):
    """The library cannot be trained from the given folder; the message says why."""


@dataclass
class TrainingSettings:
    """Hyper-parameters and trial selection (``config/console.yaml`` section ``training``)."""

    split: str = "train"
    max_epochs: int = 3000
    rollout_epochs: int = 0
    hidden: list = field(default_factory=lambda: [32, 32])
    seed: int = 0
    deploy: bool = True
    finetune_epochs: int | None = None  # None: train's default (DeploySettings)
    multistep_epochs: int | None = None
    ensemble: int = 1  # members per behaviour (train --ensemble)

    @classmethod
    def from_config(cls, tr) -> TrainingSettings:
        """From a :class:`~dmp_recognition.console.config.TrainingSection`."""
        return cls(
            split=tr.split,
            max_epochs=tr.max_epochs,
            rollout_epochs=tr.rollout_epochs,
            hidden=list(tr.hidden),
            seed=tr.seed,
            deploy=tr.deploy,
            finetune_epochs=tr.finetune_epochs,
            multistep_epochs=tr.multistep_epochs,
            ensemble=tr.ensemble,
        )


def select_trials(folder, split: str = "train") -> list:
    """Labelled trials of ``folder`` to train on (``split`` ``"all"``: every labelled trial).

    Raises
    ------
    TrainingError
        No trial folder, or no labelled trial in the split.
    """
    from dmp_recognition.datasets.trials import TrialFormatError, read_trials

    try:
        ts = read_trials(folder)
    except TrialFormatError as exc:
        raise TrainingError(str(exc)) from exc
    trials = ts.trials if split == "all" else ts.split(split)
    labelled = [t for t in trials if t.behaviour is not None and t.object is not None]
    if not labelled:
        raise TrainingError(
            f"{folder}: no labelled trials in split {split!r} ({len(ts.trials)} trials in all); "
            f"record demonstrations first"
        )
    return labelled


class QueueProgress:
    """Stand-in for ``tqdm`` (the subset the library uses) that reports ``(done, total)`` into a queue."""

    def __init__(self, queue, total: int | None = None, disable: bool = False, desc: str = "", **_kw) -> None:
        self.queue, self.total, self.desc = queue, int(total or 0), desc
        self.n = 0
        self._last = 0.0

    def update(self, n: int = 1) -> None:
        """Advance by ``n``; sends a message at most every :data:`PROGRESS_PERIOD_S`."""
        self.n += int(n)
        now = time.monotonic()
        if now - self._last >= PROGRESS_PERIOD_S:
            self._last = now
            self.queue.put(("progress", self.n, self.total, self.desc))

    def close(self) -> None:
        """Send the final count."""
        self.queue.put(("progress", self.n, self.total, self.desc))


@contextlib.contextmanager
def real_stderr():
    """``sys.stderr`` with a file descriptor while starting processes.

    multiprocessing hands ``sys.stderr.fileno()`` to its resource tracker; inside a textual app ``sys.stderr`` is
    textual's print capture, whose descriptor is -1 (``ValueError: bad value(s) in fds_to_keep``).
    """
    saved = sys.stderr
    try:
        fd = saved.fileno()
    except (AttributeError, OSError, ValueError):
        fd = -1
    if fd < 0 and sys.__stderr__ is not None:
        sys.stderr = sys.__stderr__
    try:
        yield
    finally:
        sys.stderr = saved


def _redirect_output(path: str) -> None:
    """Send this process's stdout and stderr (file descriptors 1 and 2) to ``path``: the console's terminal
    belongs to the UI."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    for target in (1, 2):
        os.dup2(fd, target)
    os.close(fd)


def train_worker(folder: str, out: str, settings: dict, queue, log_path: str = "") -> None:
    """Process entry point: train from ``folder``, save to ``out``, report on ``queue``.

    Messages: ``("progress", done, total, desc)``, then ``("done", model folder, summary)`` or
    ``("error", message)``. With ``log_path`` the worker's stdout / stderr go to that file.
    """
    try:
        if log_path:
            _redirect_output(log_path)
        import functools

        import dmp_recognition.dmp.library as library
        from dmp_recognition.recognition.deployment import can_hold_out

        library.tqdm = functools.partial(QueueProgress, queue)
        s = TrainingSettings(**settings)
        trials = select_trials(folder, s.split)
        queue.put(("started", len(trials), sorted({t.behaviour for t in trials})))
        t0 = time.monotonic()
        if s.deploy and can_hold_out(trials):
            path, summary = _train_deployed(folder, out, s, trials, queue)
        else:
            path, summary = _train_library(out, s, trials)
        summary.update(trials=len(trials), seconds=round(time.monotonic() - t0, 2))
        queue.put(("done", str(path), summary))
    except TrainingError as exc:
        queue.put(("error", str(exc)))
    except Exception as exc:  # noqa: BLE001 - every failure goes back to the console as a message
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def _train_library(out: str, s: TrainingSettings, trials: list) -> tuple:
    """The behaviour library alone (paper mode); returns (folder, summary)."""
    from dmp_recognition.dmp.library import BehaviourLibrary, DemonstrationError, demonstrations_from_trials

    lib = BehaviourLibrary(
        hidden=tuple(s.hidden), max_epochs=s.max_epochs, rollout_epochs=s.rollout_epochs, seed=s.seed, progress=True
    )
    try:
        lib.fit(demonstrations_from_trials(trials))
    except DemonstrationError as exc:
        raise TrainingError(str(exc)) from exc
    return lib.save(out), {"behaviours": list(lib.behaviours_), "configuration": "behaviour library (paper mode)"}


def _train_deployed(folder: str, out: str, s: TrainingSettings, trials: list, queue) -> tuple:
    """A deployed model folder, as ``train --data folder --out out``; returns (folder, summary)."""
    from dmp_recognition.datasets.trials import read_trials
    from dmp_recognition.dmp.library import DemonstrationError
    from dmp_recognition.recognition.deployment import DeploySettings, train_deployment

    settings = DeploySettings(
        hidden=tuple(s.hidden), max_epochs=s.max_epochs, seed=s.seed, ensemble=s.ensemble, progress=True
    )
    if s.finetune_epochs is not None:  # else train's defaults
        settings.finetune_epochs = s.finetune_epochs
    if s.multistep_epochs is not None:
        settings.multistep_epochs = s.multistep_epochs
    name = read_trials(folder).description or Path(folder).name
    try:
        dep = train_deployment(
            trials,
            out,
            settings,
            data_name=name,
            source=str(Path(folder).resolve()),
            log=lambda line: queue.put(("log", str(line))),
        )
    except DemonstrationError as exc:
        raise TrainingError(str(exc)) from exc
    return dep.folder, {"behaviours": list(dep.spec.data.behaviours), "configuration": dep.describe()}


class TrainingJob:
    """Train in a child process; report progress and the outcome (see the module docstring).

    Parameters
    ----------
    folder : str or Path
        Trial folder.
    out : str or Path
        Model folder to write.
    settings : TrainingSettings
    state : ConsoleState, optional
        Receives ``update_training`` and log lines.
    on_done : callable, optional
        ``on_done(job)`` in the reader thread once the job ended (:attr:`outcome` ``done``, ``failed`` or
        ``cancelled``; :attr:`model_path` set on success).
    """

    def __init__(self, folder, out, settings: TrainingSettings, state=None, on_done: Callable | None = None) -> None:
        self.folder, self.out, self.settings = Path(folder), Path(out), settings
        self.state, self.on_done = state, on_done
        self._ctx = multiprocessing.get_context("spawn")
        self._queue: MPQueue[Any] | None = None
        self.process: BaseProcess | None = None
        self.log_path = str(self.out) + ".log"
        self.outcome = ""
        self.error = ""
        self.model_path = ""
        self.summary: dict = {}
        self.progress = (0, 0)
        self.finished = threading.Event()
        self._cancel = threading.Event()
        self._started = 0.0
        self._reader = threading.Thread(target=self._read, name="console training reader", daemon=True)

    @property
    def running(self) -> bool:
        """True until the job ended."""
        return not self.finished.is_set()

    def _update(self, **fields) -> None:
        if self.state is not None:
            self.state.update_training(**fields)

    def _log(self, level: str, text: str) -> None:
        if self.state is not None:
            self.state.log(level, "train", text)

    def start(self) -> TrainingJob:
        """Check the folder (fast, in the caller) and start the worker process.

        Raises
        ------
        TrainingError
            The folder holds no labelled trial of the split.
        """
        trials = select_trials(self.folder, self.settings.split)
        self._started = time.monotonic()
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TrainingError(f"cannot create {self.out.parent}: {exc}") from exc
        with real_stderr():
            self._queue = self._ctx.Queue()
            self.process = self._ctx.Process(
                target=train_worker,
                name="console training",
                daemon=True,
                args=(str(self.folder), str(self.out), asdict(self.settings), self._queue, self.log_path),
            )
            self.process.start()
        self._update(
            phase="starting",
            progress=0.0,
            done=0,
            total=0,
            model_path="",
            elapsed=0.0,
            message=f"training on {len(trials)} trials of {self.folder}",
        )
        self._log("info", f"training started: {len(trials)} trials of {self.folder} -> {self.out}")
        self._reader.start()
        return self

    def cancel(self) -> None:
        """Terminate the worker."""
        self._cancel.set()
        if self.process is not None and self.process.is_alive():
            self.process.terminate()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for the end of the job; True when it ended."""
        return self.finished.wait(timeout_s)

    def _read(self) -> None:
        try:
            jobs, process = self._queue, self.process
            assert jobs is not None and process is not None  # start() sets both before it starts this reader
            while True:
                if self._cancel.is_set():
                    self.outcome = "cancelled"
                    break
                try:
                    msg = jobs.get(timeout=POLL_S)
                except queue_mod.Empty:
                    if self._cancel.is_set():
                        continue
                    if not process.is_alive():
                        code = process.exitcode
                        self.outcome, self.error = (
                            "failed",
                            (f"training process exited (code {code}) without a result; see {self.log_path}"),
                        )
                        break
                    self._update(elapsed=time.monotonic() - self._started)
                    continue
                kind = msg[0]
                if kind == "started":
                    self._update(phase="running", message=f"training {', '.join(msg[2])} on {msg[1]} trials")
                elif kind == "progress":
                    done, total = int(msg[1]), int(msg[2])
                    self.progress = (done, total)
                    self._update(
                        phase="running",
                        done=done,
                        total=total,
                        progress=done / total if total else 0.0,
                        elapsed=time.monotonic() - self._started,
                    )
                elif kind == "log":
                    self._log("info", msg[1])
                elif kind == "done":
                    self.outcome, self.model_path, self.summary = "done", msg[1], msg[2]
                    break
                elif kind == "error":
                    self.outcome, self.error = "failed", msg[1]
                    break
        finally:
            if self.process is not None:
                self.process.join(JOIN_S)
            elapsed = time.monotonic() - self._started
            if self.outcome == "done":
                self._update(
                    phase="done",
                    progress=1.0,
                    model_path=self.model_path,
                    elapsed=elapsed,
                    message=f"model {self.model_path} ({', '.join(self.summary.get('behaviours', []))}) "
                    f"in {elapsed:.1f} s",
                )
                self._log(
                    "ok",
                    f"training done in {elapsed:.1f} s: {self.model_path} "
                    f"({self.summary.get('configuration', 'behaviour library')})",
                )
            elif self.outcome == "cancelled":
                self._update(phase="cancelled", message="training cancelled", elapsed=elapsed)
                self._log("warn", "training cancelled")
            else:
                self.outcome = self.outcome or "failed"
                self._update(phase="failed", message=self.error, elapsed=elapsed)
                self._log("error", f"training failed: {self.error}")
            self.finished.set()
            if self.on_done is not None:
                self.on_done(self)
