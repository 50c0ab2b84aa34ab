"""One schema layer for every YAML file and rosparam tree of the package.

A configuration section is a plain :func:`dataclasses.dataclass` marked with :func:`section`; its fields carry the
types, the defaults and (through :class:`typing.Annotated` with :class:`pydantic.Field`) the ranges, in one place.
:func:`validate` turns a mapping (parsed YAML, ``rospy.get_param("~")``) into that dataclass, recursively, and
rejects unknown keys, wrong types (strictly: ``'no'`` is not a bool, ``"5"`` is not a number), NaN/inf and values
out of range. Every failure is one :class:`ConfigError` whose message is a single line naming the key::

    from typing import Annotated
    from pydantic import Field
    from dmp_recognition import schema

    @schema.section
    @dataclass
    class Segmentation:
        speed_threshold: Annotated[float, Field(gt=0, le=10)] = 0.05   # m/s
        confirm_frames: Annotated[int, Field(ge=1, le=100)] = 3

    seg = schema.validate(Segmentation, {"speed_threshold": 0.1}, where="segmentation")

CLIs wrap their start-up in :func:`exit_on_config_error`, which prints ``error: <key>: <reason>`` and exits 2.
YAML lists are accepted where a field is a ``tuple`` (strict mode would otherwise refuse them).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import os
import sys
import types
import typing
from collections.abc import Iterator, Mapping
from typing import Any, TypeVar

import yaml
from pydantic import ConfigDict, TypeAdapter, ValidationError

T = TypeVar("T")

#: the pydantic configuration every section gets: no unknown keys, finite floats only (strict types: _prepare)
SECTION_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)

_ADAPTERS: dict[type, TypeAdapter] = {}


class ConfigError(ValueError):
    """A configuration value is unknown, missing, of the wrong type or out of range (one line, names the key)."""

    def __init__(self, key: str, reason: str):
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}" if key else reason)


def section(cls: type[T]) -> type[T]:
    """Mark a dataclass as a configuration section (unknown keys rejected, strict types, finite floats)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} must be a dataclass")
    cls.__pydantic_config__ = SECTION_CONFIG  # type: ignore[attr-defined]
    return cls


def _adapter(cls: type) -> TypeAdapter:
    if cls not in _ADAPTERS:
        _ADAPTERS[cls] = TypeAdapter(cls)
    return _ADAPTERS[cls]


def _prepare(cls: Any, data: Any, path: str) -> Any:
    """Walk ``data`` along the dataclass' type hints: lists become tuples where a field is a tuple, and the
    coercions pydantic's lax mode would make are refused (``'no'`` or ``1`` for a bool, ``"5"`` for a number)."""
    if not isinstance(data, Mapping) or not dataclasses.is_dataclass(cls):
        return data
    hints = typing.get_type_hints(cls, include_extras=True)
    out = dict(data)
    for f in dataclasses.fields(cls):
        if f.name in out:
            out[f.name] = _convert(hints.get(f.name, Any), out[f.name], f"{path}.{f.name}" if path else f.name)
    return out


def _strict_scalar(tp: Any, value: Any, path: str) -> None:
    if tp is bool and not isinstance(value, bool):
        raise ConfigError(path, f"must be true or false (got {value!r})")
    if tp in (int, float) and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise ConfigError(path, f"must be a number (got {value!r})")
    if tp is int and isinstance(value, float):
        raise ConfigError(path, f"must be a whole number (got {value!r})")
    if tp is str and not isinstance(value, str):
        raise ConfigError(path, f"must be a string (got {value!r})")


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Annotated:
        return _convert(args[0], value, path)
    if dataclasses.is_dataclass(tp):
        return _prepare(tp, value, path)
    if tp in (bool, int, float, str):
        _strict_scalar(tp, value, path)
        return value
    if origin is tuple and isinstance(value, list):
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}.{i}") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"needs {len(args)} values (got {len(value)}: {value!r})")
        return tuple(_convert(a, v, f"{path}.{i}") for i, (a, v) in enumerate(zip(args, value)))
    if origin is list and isinstance(value, list) and args:
        return [_convert(args[0], v, f"{path}.{i}") for i, v in enumerate(value)]
    if origin is dict and isinstance(value, Mapping) and len(args) == 2:
        return {k: _convert(args[1], v, f"{path}.{k}") for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return value
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return _convert(options[0], value, path)
        for a in options:
            if dataclasses.is_dataclass(a) and isinstance(value, Mapping):
                return _prepare(a, value, path)
            if typing.get_origin(a) is tuple and isinstance(value, list):
                return _convert(a, value, path)
    return value


def format_error(err: ValidationError, where: str = "") -> ConfigError:
    """The first error of a pydantic ValidationError as one ConfigError naming the dotted key."""
    first = err.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in first["loc"])
    key = ".".join(p for p in (where, loc) if p)
    kind = first["type"]
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        reason = "unknown key (a typo? see the documented keys of this section)"
    elif kind == "missing":
        reason = "missing required key"
    else:
        got = first.get("input")
        shown = repr(got)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        reason = f"{first['msg']} (got {shown})"
    n = err.error_count()
    if n > 1:
        reason += f" (and {n - 1} more error{'s' if n > 2 else ''})"
    return ConfigError(key, reason)


def validate(cls: type[T], data: Mapping | None, *, where: str = "") -> T:
    """Validate ``data`` (a mapping; None = all defaults) into the section dataclass ``cls``.

    Raises
    ------
    ConfigError
        One line naming the key (``where`` is prefixed to it, e.g. ``"segmentation"``).
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(where, f"must be a mapping of keys to values (got {type(data).__name__})")
    try:
        return _adapter(cls).validate_python(_prepare(cls, data, where))
    except ValidationError as err:
        raise format_error(err, where) from None


def to_dict(obj: Any) -> dict:
    """A section (dataclass) as a plain dict of builtins (tuples as lists), e.g. to write YAML."""

    def plain(v: Any) -> Any:
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(dataclasses.asdict(obj))


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML file whose top level is a mapping (an empty file is ``{}``).

    Raises
    ------
    ConfigError
        The file is missing or unreadable, is not valid YAML, or its top level is not a mapping.
    """
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(p, "no such file") from None
    except OSError as err:
        raise ConfigError(p, f"cannot read: {err.strerror or err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(p, f"not valid YAML{at}: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(p, f"the top level must be a mapping (got {type(data).__name__})")
    return data


def merge(base: Mapping, overrides: Mapping | None) -> dict:
    """Deep merge: mappings are merged key by key, any other value in ``overrides`` replaces the base's."""
    out = copy.deepcopy(dict(base))
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@contextlib.contextmanager
def exit_on_config_error(prog: str | None = None) -> Iterator[None]:
    """For CLIs and nodes: a :class:`ConfigError` raised inside becomes ``error: <key>: <reason>`` and exit code 2."""
    try:
        yield
    except ConfigError as err:
        name = prog or os.path.basename(sys.argv[0] or "dmp_recognition")
        print(f"{name}: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
