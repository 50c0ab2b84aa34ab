"""Shared helpers of the command-line tools: error reporting without tracebacks, the data and mode options."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from dmp_recognition.datasets.trials import TrialFormatError
from dmp_recognition.dmp.library import DemonstrationError, ModelFormatError
from dmp_recognition.preprocessing import PreprocessingError
from dmp_recognition.recognition.recognizer import RecognizerInputError


class OptionError(ValueError):
    """A command-line option has a value that cannot be used."""


USER_ERRORS = (
    OptionError,
    TrialFormatError,
    ModelFormatError,
    DemonstrationError,
    PreprocessingError,
    RecognizerInputError,
    FileNotFoundError,
    FileExistsError,
    PermissionError,
    KeyError,
)


def run_cli(main: Callable[[list | None], int], argv: list | None = None) -> int:
    """Run ``main``; print known user errors as one clear line on stderr and return exit code 2."""
    try:
        return int(main(argv) or 0)
    except USER_ERRORS as exc:
        prog = sys.argv[0].rsplit("/", 1)[-1] if sys.argv and sys.argv[0] else "dmp_recognition"
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


# ---------------------------------------------------------------------------------------------------------------
# data and mode options shared by evaluate and compare


def add_data_arguments(p, required: bool = True) -> None:
    """``--data DIR | --generate | --lasa``, ``--split`` and ``--seed``."""
    src = p.add_mutually_exclusive_group(required=required)
    src.add_argument("--data", help="trial folder (manifest.json): your own recordings")
    src.add_argument("--generate", action="store_true", help="the generated reaching set (seed --seed)")
    src.add_argument("--lasa", action="store_true", help="LASA handwriting (test demos 4-6)")
    p.add_argument("--split", default="test", help="split of --data to evaluate (default: test)")
    p.add_argument("--seed", type=int, default=2010, help="data seed for --generate (default: 2010)")


def add_mode_arguments(p) -> None:
    """``--mode``, ``--mode-params`` and ``--threshold`` (the recognizer factory's inputs)."""
    from dmp_recognition.recognition.modes import mode_names

    p.add_argument(
        "--mode",
        default=None,
        choices=[*mode_names(), "recommended", "deployed"],
        help="recognizer mode (default: deployed for a deployed model folder, else paper); deployed = "
        "the folder's configuration (docs/deploy.md); recommended = the recommended configuration "
        "(docs/modes.md), with the model folder's rest_check.json if it has one",
    )
    p.add_argument(
        "--mode-params",
        default="",
        help="parameters of the mode as a YAML mapping, e.g. '{horizon: 3, integrator: midpoint}'",
    )
    p.add_argument(
        "--threshold", type=float, default=None, help="decision threshold (default: the mode's; paper: Upsilon 1.9)"
    )


def mode_from_arguments(a, model_folder) -> tuple[str, dict]:
    """(mode, parameters) from ``--mode``, ``--mode-params`` and ``--threshold``."""
    import yaml

    from dmp_recognition.recognition.modes import recommended

    try:
        extra = yaml.safe_load(a.mode_params) if a.mode_params else {}
    except yaml.YAMLError as exc:
        raise OptionError(f"--mode-params is not YAML: {str(exc).splitlines()[0]}") from None
    if extra is None:
        extra = {}
    if not isinstance(extra, dict):
        raise OptionError(f"--mode-params must be a mapping such as '{{horizon: 3}}', got {a.mode_params!r}")
    mode, params = recommended(model_folder) if a.mode == "recommended" else (a.mode or "paper", {})
    params.update({k: (tuple(v) if isinstance(v, list) else v) for k, v in extra.items()})
    if a.threshold is not None:
        params["threshold"] = a.threshold
    return mode, params


def data_from_arguments(a, split: str | None = None):
    """(trial set, its trials of ``split`` (default ``--split``; "test" for the generated sets), data set name)."""
    if a.data:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
        name = ts.description or Path(a.data).name
        trials = ts.split(split or a.split)
        name = f"{name} ({a.data})"
    elif a.generate:
        from dmp_recognition.datasets.reaching import generate_reaching

        ts = generate_reaching(seed=a.seed)
        trials, name = ts.split(split or "test"), f"generated reaching set, seed {a.seed}"
    else:
        from dmp_recognition.datasets.lasa import load_lasa

        ts = load_lasa()
        trials, name = ts.split(split or "test"), "LASA handwriting"
    if not trials:
        raise OptionError(f"no trials in split {split or a.split!r} of {name}")
    return ts, trials, name


def check_model_for_data(library, ts, trials) -> float:
    """Check that ``library`` can recognise ``trials`` of ``ts`` (behaviours, dimension, units); returns the
    stream's rate (Hz: the manifest's ``rate_hz`` checked against the timestamps)."""
    from dmp_recognition.preprocessing import stream_rate

    missing = {tr.behaviour for tr in trials if tr.behaviour is not None} - set(library.behaviours_)
    if missing:
        raise OptionError(f"the model does not know the behaviours {sorted(missing)} of the trials")
    if ts.dim != library.dim_:
        raise OptionError(f"the model is {library.dim_}-D but the trials are {ts.dim}-D")
    if ts.units != library.units:
        raise OptionError(f"the trials are in {ts.units!r} but the model in {library.units!r}: convert the trials")
    return stream_rate(trials, declared=ts.rate_hz)
