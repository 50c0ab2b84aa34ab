"""Commands of the operator console: parsing the command line and dispatching to the stack client, the
recorder and the training job. No textual and no rospy here; keys of the app map to these commands
(:data:`COMMANDS` is also the help text and the table of docs/reference/console.md).

Every command returns at once; results arrive in the event log of the
:class:`~dmp_recognition.console.state.ConsoleState` when the service answers (or times out).
"""

from __future__ import annotations

import math
import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dmp_recognition.console.config import ConsoleConfig, ConsoleConfigError, recording_source, resolve_path


class CommandError(ValueError):
    """A command line cannot be parsed or run now; the message says why (shown in the event log)."""


@dataclass(frozen=True)
class CommandSpec:
    """One command: name, usage, what it does, its key(s) in the app and aliases."""

    name: str
    usage: str
    help: str
    keys: str = ""
    aliases: tuple = ()


COMMANDS = (
    CommandSpec("arm", "arm", "arm the robot (controller ~arm true)", "a"),
    CommandSpec("disarm", "disarm", "disarm the robot (controller ~arm false)", "d"),
    CommandSpec(
        "estop",
        "estop",
        "latch the e-stop: stop every joint, abort the reaction, disarm (controller ~estop)",
        "e, Ctrl+E (also while typing)",
        ("e-stop", "stop"),
    ),
    CommandSpec(
        "reset", "reset", "clear a latched e-stop (controller ~reset); arm again to move", "r", ("estop-reset",)
    ),
    CommandSpec(
        "episode",
        "episode",
        "end the running episode and forget the motion history (recognizer ~reset)",
        "x",
        ("reset-episode",),
    ),
    CommandSpec(
        "upsilon",
        "upsilon VALUE",
        "set the decision threshold Upsilon (>= 1; inf never decides; recognizer ~set_threshold)",
        "u (types 'upsilon ')",
        ("threshold",),
    ),
    CommandSpec(
        "load",
        "load MODEL_FOLDER",
        "switch the recognizer to another behaviour library (recognizer ~load_model)",
        "l (types 'load ')",
        ("model",),
    ),
    CommandSpec("select", "select BEHAVIOUR OBJECT", "label of the next recording", "b / o cycle behaviour / object"),
    CommandSpec(
        "record",
        "record [BEHAVIOUR OBJECT] [--new]",
        "record the next motion (LCM, speed threshold) as "
        "a trial into the trial folder; a behaviour the loaded model does not know needs --new",
        "n",
    ),
    CommandSpec(
        "undo",
        "undo",
        "delete the last recording made since the console started from the trial folder (again: the one before)",
        "",
        ("delete-last",),
    ),
    CommandSpec("folder", "folder [DIR]", "show or set the trial folder used by record and train"),
    CommandSpec(
        "train",
        "train [--epochs N] [--split train|validation|test|all] [--no-switch]",
        "retrain the behaviour library from the trial folder, then load it into the recognizer",
        "t (types 'train')",
    ),
    CommandSpec("cancel", "cancel", "cancel the running recording and training", "c"),
    CommandSpec("clear", "clear", "clear the event log"),
    CommandSpec("help", "help [COMMAND]", "list the commands", "?"),
    CommandSpec(
        "quit", "quit", "leave the console (a running recording / training is cancelled)", "q, Ctrl+Q", ("exit",)
    ),
)
_BY_NAME = {c.name: c for c in COMMANDS}
_ALIASES = {a: c.name for c in COMMANDS for a in (c.name, *c.aliases)}


def parse_command(text: str) -> tuple:
    """``(command name, [arguments])`` of a command line (shell-like quoting; aliases resolved).

    Raises
    ------
    CommandError
        Empty line, unbalanced quotes or unknown command (with the list of commands).
    """
    try:
        words = shlex.split(text.strip())
    except ValueError as exc:
        raise CommandError(f"cannot parse {text!r}: {exc}") from exc
    if not words:
        raise CommandError("empty command (type help for the list)")
    name = _ALIASES.get(words[0].lower())
    if name is None:
        raise CommandError(f"unknown command {words[0]!r}; commands: {', '.join(c.name for c in COMMANDS)}")
    return name, words[1:]


def parse_threshold(text: str) -> float:
    """Upsilon from text (``inf`` allowed); raises :class:`CommandError` unless >= 1."""
    try:
        v = float(text)
    except ValueError:
        raise CommandError(f"Upsilon must be a number >= 1 or inf, got {text!r}") from None
    if math.isnan(v) or v < 1.0:
        raise CommandError(f"Upsilon must be >= 1 (the ratio of the two highest signals), got {text}")
    return v


def count_trials(folder: Path) -> int:
    """Trials listed in ``folder/manifest.json`` (0 when there is none or it is unreadable)."""
    from dmp_recognition.datasets.trials import TrialFormatError, read_manifest

    try:
        return len(read_manifest(folder)["trials"])
    except TrialFormatError:
        return 0


def _default_recorder(settings, folder, behaviour, obj, state, on_done):
    from dmp_recognition.console.recording import DemonstrationRecorder

    return DemonstrationRecorder(settings, folder, behaviour, obj, state=state, on_done=on_done)


def _default_trainer(folder, out, settings, state, on_done):
    from dmp_recognition.console.training import TrainingJob

    return TrainingJob(folder, out, settings, state=state, on_done=on_done)


class Dispatcher:
    """Runs commands (see :data:`COMMANDS`).

    Parameters
    ----------
    client : StackClient
    state : ConsoleState
    config : ConsoleConfig
    recorder_factory : callable, optional
        ``(settings, folder, behaviour, obj, state, on_done) -> recorder`` with ``start()``, ``cancel()``,
        ``running`` (default: :class:`~dmp_recognition.console.recording.DemonstrationRecorder`).
    trainer_factory : callable, optional
        ``(folder, out, settings, state, on_done) -> job`` with ``start()``, ``cancel()``, ``running``,
        ``outcome``, ``model_path`` (default: :class:`~dmp_recognition.console.training.TrainingJob`).
    recorder_settings : RecorderSettings, optional
        Default: built from ``config.recording`` and the VZ4000 configuration at the first recording.
    on_quit, on_clear : callable, optional
        Called by ``quit`` and ``clear`` (the app).
    """

    def __init__(
        self,
        client,
        state,
        config: ConsoleConfig,
        recorder_factory: Callable | None = None,
        trainer_factory: Callable | None = None,
        recorder_settings=None,
        on_quit: Callable | None = None,
        on_clear: Callable | None = None,
    ) -> None:
        self.client, self.state, self.config = client, state, config
        self.recorder_factory = recorder_factory or _default_recorder
        self.trainer_factory = trainer_factory or _default_trainer
        self.recorder_settings = recorder_settings  # fixed settings (tests); None: resolved at each recording
        self.on_quit, self.on_clear = on_quit, on_clear
        self.folder = resolve_path(config.recording.folder)
        self.models_folder = resolve_path(config.training.models_folder)
        self.recorder = None
        self.trainer = None
        self.recorded: list = []  # (folder, trial id) of the recordings made since start-up, oldest first
        self._refresh_folder()
        try:
            objects = self._settings().objects
        except CommandError as exc:
            objects = []
            self.state.log("warn", "record", str(exc))
        self.state.set_choices(config.recording.behaviours, objects)

    # ------------------------------------------------------------------ entry points
    def execute(self, text: str) -> bool:
        """Run one command line; errors go to the event log. Returns False when the line was rejected."""
        try:
            name, args = parse_command(text)
            getattr(self, f"_cmd_{name}")(args)
            return True
        except CommandError as exc:
            self.state.log("error", "console", str(exc))
            return False
        except Exception as exc:  # noqa: BLE001 - an unexpected failure is shown; the console keeps running
            self.state.log("error", "console", f"{text.strip()!r} failed: {type(exc).__name__}: {exc}")
            return False

    def shutdown(self) -> None:
        """Cancel a running recording / training (on quit)."""
        for job in (self.recorder, self.trainer):
            if job is not None and job.running:
                job.cancel()

    # ------------------------------------------------------------------ helpers
    def _report(self, label: str, fut, on_ok: Callable | None = None) -> None:
        def done(f) -> None:
            r = f.result()
            if r.ok:
                self.state.log("ok", "command", f"{label}: {r.message} ({r.seconds * 1e3:.0f} ms)")
                if on_ok is not None:
                    on_ok(r)
            else:
                self.state.log("error", "command", f"{label} FAILED: {r.message}")

        fut.add_done_callback(done)

    @staticmethod
    def _no_args(name: str, args: list) -> None:
        if args:
            raise CommandError(f"{name} takes no arguments (usage: {_BY_NAME[name].usage})")

    def _refresh_folder(self) -> None:
        from dmp_recognition.console.trial_folder import class_counts

        self.state.update_recording(
            folder=str(self.folder),
            trials=count_trials(self.folder),
            counts=class_counts(self.folder),
            min_per_class=self.config.recording.min_per_class,
        )

    def _recorded(self, recorder) -> None:
        """A recording ended: counts refreshed; a saved trial is remembered (``undo``) and checked for duplicates."""
        from dmp_recognition.console.trial_folder import find_duplicate

        self._refresh_folder()
        trial_id = getattr(recorder, "trial_id", None)
        if getattr(recorder, "outcome", None) != "done" or not trial_id:
            return
        self.recorded.append((self.folder, trial_id))
        twin = find_duplicate(self.folder, trial_id)
        if twin is not None:
            self.state.log(
                "warn",
                "record",
                f"trial {trial_id} is a duplicate of {twin} (the same hand trajectory "
                f"within 0.1 mm): the stream repeats itself? delete it with undo",
            )

    # ------------------------------------------------------------------ robot
    def _cmd_arm(self, args: list) -> None:
        self._no_args("arm", args)
        self.state.log("info", "command", "arm requested")
        self._report("arm", self.client.arm(True))

    def _cmd_disarm(self, args: list) -> None:
        self._no_args("disarm", args)
        self.state.log("info", "command", "disarm requested")
        self._report("disarm", self.client.arm(False))

    def _cmd_estop(self, _args: list) -> None:
        fut = self.client.estop()  # first: nothing may delay the e-stop
        self.state.log("error", "command", "E-STOP requested")
        self._report("e-stop", fut)

    def _cmd_reset(self, args: list) -> None:
        self._no_args("reset", args)
        self.state.log("info", "command", "e-stop reset requested")
        self._report("e-stop reset", self.client.reset_estop())

    # ------------------------------------------------------------------ recognizer
    def _cmd_episode(self, args: list) -> None:
        self._no_args("episode", args)
        self.state.expect_episode_reset()
        self.state.log("info", "command", "episode reset requested")
        self._report("episode reset", self.client.reset_episode())

    def _cmd_upsilon(self, args: list) -> None:
        if len(args) != 1:
            raise CommandError(f"usage: {_BY_NAME['upsilon'].usage}")
        value = parse_threshold(args[0])

        def ok(r) -> None:
            if r.data.get("applied", True):
                self.state.set_threshold_shown(value)

        self.state.log("info", "command", f"Upsilon {value:g} requested")
        self._report(f"Upsilon {value:g}", self.client.set_threshold(value), ok)

    def _cmd_load(self, args: list) -> None:
        if len(args) != 1:
            raise CommandError(f"usage: {_BY_NAME['load'].usage}")
        self.load_model(args[0])

    def load_model(self, path: str) -> None:
        """Ask the recognizer to load the model folder ``path`` (resolved here when it exists locally)."""
        local = resolve_path(path)
        if (local / "metadata.json").is_file():
            sent = str(local)
        else:
            sent = path
            self.state.log(
                "warn",
                "command",
                f"{local} holds no model here (metadata.json); sending {path!r} as typed for the recognizer to resolve",
            )

        def ok(r) -> None:
            self.state.set_model_shown(sent, r.data.get("behaviours", []))
            if not r.data.get("applied", True):
                self.state.log("info", "recognizer", "the new model applies when the current episode ends")

        self.state.log("info", "command", f"load model {sent} requested")
        self._report(f"load model {sent}", self.client.load_model(sent), ok)

    # ------------------------------------------------------------------ recording
    def _cmd_select(self, args: list) -> None:
        if len(args) != 2:
            raise CommandError(f"usage: {_BY_NAME['select'].usage}")
        self.state.select(args[0], args[1])
        self.state.log("info", "console", f"next recording: {args[0]} on {args[1]}")

    def _cmd_folder(self, args: list) -> None:
        if len(args) > 1:
            raise CommandError(f"usage: {_BY_NAME['folder'].usage}")
        if args:
            if self.recorder is not None and self.recorder.running:
                raise CommandError("a recording is running; cancel it (c) before changing the folder")
            self.folder = resolve_path(args[0])
            self._refresh_folder()
        self.state.log("info", "console", f"trial folder {self.folder} ({count_trials(self.folder)} trials)")

    def _settings(self):
        """Recorder settings: fixed ones, or resolved now (the recognizer's LCM input may have become known)."""
        if self.recorder_settings is not None:
            s = self.recorder_settings
        else:
            from dmp_recognition.console.recording import RecorderSettings

            try:
                source = recording_source(self.config.recording, self.state.recognizer_source)
            except ConsoleConfigError as exc:
                raise CommandError(f"cannot record: {exc}") from exc
            s = RecorderSettings.from_config(self.config.recording, source)
        self.state.update_recording(source=f"LCM {s.lcm_url or '(default URL)'} {s.channel}, wrist {s.wrist}")
        return s

    def _cmd_record(self, args: list) -> None:
        new = "--new" in args
        args = [a for a in args if a != "--new"]
        if len(args) not in (0, 2):
            raise CommandError(f"usage: {_BY_NAME['record'].usage}")
        if self.recorder is not None and self.recorder.running:
            raise CommandError("a recording is already running (cancel it with c)")
        settings = self._settings()
        if args:
            self.state.select(args[0], args[1])
        snap = self.state.snapshot()
        sel = snap.selection
        if not sel.behaviour or not sel.object:
            raise CommandError("choose a label first: record BEHAVIOUR OBJECT (or b / o)")
        known = snap.recognition.behaviours
        if known and sel.behaviour not in known and not new:
            raise CommandError(
                f"behaviour {sel.behaviour!r} is not in the loaded model ({', '.join(known)}); to "
                f"record a new behaviour: record {sel.behaviour} {sel.object} --new"
            )
        if settings.objects and sel.object not in settings.objects:
            raise CommandError(
                f"object {sel.object!r} has no marker in the recording source (objects: {', '.join(settings.objects)})"
            )
        from dmp_recognition.console.recording import RecordingError

        try:
            rec = self.recorder_factory(settings, self.folder, sel.behaviour, sel.object, self.state, self._recorded)
            rec.start()
        except RecordingError as exc:
            self.state.update_recording(phase="failed", message=str(exc))
            raise CommandError(f"cannot record: {exc}") from exc
        self.recorder = rec

    def _cmd_undo(self, args: list) -> None:
        from dmp_recognition.console.trial_folder import remove_trial
        from dmp_recognition.datasets.trials import TrialFormatError

        self._no_args("undo", args)
        if self.recorder is not None and self.recorder.running:
            raise CommandError("a recording is running; cancel it (c) first")
        if not self.recorded:
            raise CommandError("no recording made since the console started to delete")
        folder, trial_id = self.recorded[-1]
        try:
            left = remove_trial(folder, trial_id)
        except (TrialFormatError, OSError) as exc:
            raise CommandError(f"cannot delete {trial_id}: {exc}") from exc
        self.recorded.pop()
        self._refresh_folder()
        self.state.log("ok", "record", f"deleted trial {trial_id} from {folder} ({left} trials left)")

    # ------------------------------------------------------------------ training
    def _cmd_train(self, args: list) -> None:
        from dmp_recognition.console.training import TrainingError, TrainingSettings

        if self.trainer is not None and self.trainer.running:
            raise CommandError("training is already running (cancel it with c)")
        settings = TrainingSettings.from_config(self.config.training)
        switch = self.config.training.switch
        it = iter(args)
        for a in it:
            if a == "--no-switch":
                switch = False
            elif a == "--switch":
                switch = True
            elif a in ("--epochs", "--split"):
                v = next(it, None)
                if v is None:
                    raise CommandError(f"{a} needs a value (usage: {_BY_NAME['train'].usage})")
                if a == "--epochs":
                    if not v.isdigit() or int(v) < 1:
                        raise CommandError(f"--epochs must be a positive integer, got {v!r}")
                    settings.max_epochs = int(v)
                else:
                    if v not in ("train", "validation", "test", "all"):
                        raise CommandError(f"--split must be train, validation, test or all, got {v!r}")
                    settings.split = v
            else:
                raise CommandError(f"unknown option {a!r} (usage: {_BY_NAME['train'].usage})")
        out = self.models_folder / time.strftime("%Y%m%d_%H%M%S")
        k = 1
        while out.exists():
            out = self.models_folder / f"{time.strftime('%Y%m%d_%H%M%S')}_{k}"
            k += 1

        def done(job) -> None:
            if job.outcome == "done" and switch:
                self.load_model(job.model_path)
            elif job.outcome == "done":
                self.state.log("info", "train", f"not switching (--no-switch): load {job.model_path}")

        try:
            job = self.trainer_factory(self.folder, out, settings, self.state, done)
            job.start()
        except TrainingError as exc:
            self.state.update_training(phase="failed", message=str(exc))
            raise CommandError(f"cannot train: {exc}") from exc
        self.trainer = job

    def _cmd_cancel(self, args: list) -> None:
        self._no_args("cancel", args)
        cancelled: list[str] = []
        if self.recorder is not None and self.recorder.running:
            self.recorder.cancel()
            cancelled.append("recording")
        if self.trainer is not None and self.trainer.running:
            self.trainer.cancel()
            cancelled.append("training")
        if not cancelled:
            raise CommandError("nothing to cancel (no recording or training running)")
        self.state.log("warn", "command", f"cancel: {' and '.join(cancelled)}")

    # ------------------------------------------------------------------ console
    def _cmd_clear(self, args: list) -> None:
        self._no_args("clear", args)
        if self.on_clear is not None:
            self.on_clear()

    def _cmd_help(self, args: list) -> None:
        specs: tuple[CommandSpec, ...] = COMMANDS
        if args:
            name = _ALIASES.get(args[0].lower())
            if name is None:
                raise CommandError(f"unknown command {args[0]!r}")
            specs = (_BY_NAME[name],)
        for c in specs:
            keys = f"  [key {c.keys}]" if c.keys else ""
            self.state.log("info", "help", f"{c.usage:<40} {c.help}{keys}")

    def _cmd_quit(self, args: list) -> None:
        self._no_args("quit", args)
        self.shutdown()
        if self.on_quit is not None:
            self.on_quit()
