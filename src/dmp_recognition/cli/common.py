"""Shared helpers of the command-line tools: error reporting without tracebacks."""

from __future__ import annotations

import sys
from collections.abc import Callable

from dmp_recognition.datasets.trials import TrialFormatError
from dmp_recognition.dmp.library import DemonstrationError, ModelFormatError
from dmp_recognition.preprocessing import PreprocessingError
from dmp_recognition.recognition.recognizer import RecognizerInputError

USER_ERRORS = (TrialFormatError, ModelFormatError, DemonstrationError, PreprocessingError, RecognizerInputError,
               FileNotFoundError, FileExistsError, PermissionError, KeyError)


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
