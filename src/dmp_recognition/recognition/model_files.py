"""JSON model files of the recognizer (noise models, onset priors, rest checks): atomic writes, checked reads.

Every file is a JSON object with ``format`` and ``version`` fields; :func:`read_json` refuses anything else with an
error of the caller's type that names the file and the problem (never a bare traceback, never a silent default).
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_json(path: str | os.PathLike, data: dict) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (temporary sibling file flushed to disk, then one rename);
    returns the path. A crash at any point leaves the old file or the new one, never a partial one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_json(path: str | os.PathLike, fmt: str, version: int, error=ValueError, what: str = "model") -> dict:
    """Read a JSON model file of format ``fmt`` and ``version``; raises ``error`` naming the problem."""
    path = Path(path)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{what} file {path} does not exist") from None
    except RecursionError:
        raise error(f"{what} file {path} is not valid JSON: nested too deeply") from None
    except (OSError, ValueError) as exc:
        raise error(f"{what} file {path} is not valid JSON: {exc}") from None
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise error(f"{path} is not a {fmt} file")
    if d.get("version") != version:
        raise error(f"{path}: version {d.get('version')} is not supported")
    return d
