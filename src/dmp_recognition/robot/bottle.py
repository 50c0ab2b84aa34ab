"""YARP bottle text: encoding of commands and parsing of replies (the text carrier's data format).

Rules (YARP protocol documentation): ints ``-15``; floats always contain a period (``10.0``); strings are bare
when alphanumeric, else double-quoted with backslash escapes; lists in parentheses; vocabs bare (``set``) or in
brackets (``[set]``). Controlboard replies look like ``[is] enc 10.0 [tsta] 1 1797285213.24 [ok]`` (the envelope
stamp ``[tsta] <seq> <time>`` may be absent), ``[ok]``, ``[fail]`` or ``[nak]``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from dmp_recognition.robot.errors import YarpProtocolError


class Vocab(str):
    """A YARP vocab (short identifier such as ``set``, ``ok``); equal to the plain string."""

    __slots__ = ()

    def __repr__(self) -> str:
        return f"Vocab({str(self)!r})"


_BARE_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_INT_RE = re.compile(r"^[+-]?\d+$")
_FLOAT_RE = re.compile(r"^[+-]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?$")


def format_float(x: float) -> str:
    """Float as YARP text, always with a period (``10.0``, ``-0.25``, ``1.0e-05``); ValueError when not finite."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot send a non-finite number to YARP: {x}")
    s = repr(x)
    if "e" in s or "E" in s:
        mant, exp = s.lower().split("e")
        if "." not in mant:
            mant += ".0"
        return f"{mant}e{exp}"
    return s if "." in s else s + ".0"


def format_value(v, vocab_style: str = "bare") -> str:
    """One value as bottle text (Vocab, bool, int, float, str, list/tuple)."""
    if isinstance(v, Vocab):
        return f"[{v}]" if vocab_style == "brackets" else str(v)
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return format_float(v)
    if isinstance(v, str):
        if _BARE_RE.match(v):
            return v
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "(" + " ".join(format_value(x, vocab_style) for x in v) + ")"
    if hasattr(v, "__float__"):  # numpy scalars
        f = float(v)
        return str(int(f)) if isinstance(v, int) else format_float(f)
    raise TypeError(f"cannot write {type(v).__name__} as YARP bottle text")


def format_bottle(items, vocab_style: str = "bare") -> str:
    """A whole bottle (sequence of values) as one line of text, without newline."""
    return " ".join(format_value(v, vocab_style) for v in items)


def _tokens(text: str):
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
        elif c in "()":
            yield c
            i += 1
        elif c == "[":
            j = text.find("]", i)
            if j < 0:
                raise YarpProtocolError(f"unclosed '[' in {text!r}")
            yield Vocab(text[i + 1 : j])
            i = j + 1
        elif c == '"':
            j, buf = i + 1, []
            while j < n and text[j] != '"':
                if text[j] == "\\" and j + 1 < n:
                    j += 1
                buf.append(text[j])
                j += 1
            if j >= n:
                raise YarpProtocolError(f"unclosed string in {text!r}")
            yield ("str", "".join(buf))
            i = j + 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in "()[]":
                j += 1
            yield text[i:j]
            i = j


def _atom(tok):
    if isinstance(tok, Vocab):
        return tok
    if isinstance(tok, tuple):
        return tok[1]
    if _INT_RE.match(tok):
        return int(tok)
    if _FLOAT_RE.match(tok) or tok.lower() in ("inf", "-inf", "nan"):
        return float(tok)
    return tok


def parse_bottle(text: str) -> list:
    """Parse one line of bottle text into Python values (int, float, str, Vocab, nested lists)."""
    stack: list = [[]]
    for tok in _tokens(text.strip()):
        if tok == "(":
            stack.append([])
        elif tok == ")":
            if len(stack) == 1:
                raise YarpProtocolError(f"unbalanced ')' in {text!r}")
            lst = stack.pop()
            stack[-1].append(lst)
        else:
            stack[-1].append(_atom(tok))
    if len(stack) != 1:
        raise YarpProtocolError(f"unbalanced '(' in {text!r}")
    return stack[0]


STATUS_WORDS = ("ok", "fail", "nak", "ack", "nack")


@dataclass
class Reply:
    """A parsed RPC reply.

    Attributes
    ----------
    status : str
        ``ok``, ``fail``, ``nak``, ``ack``, ``nack`` or ``""`` (no status word).
    values : list
        Payload after ``[is]`` (echoed vocab removed), or the whole bottle when there is no ``[is]``.
    stamp : tuple or None
        (sequence, time) of the ``[tsta]`` envelope, when present.
    text : str
        The raw reply line.
    """

    status: str
    values: list
    stamp: tuple | None
    text: str

    @property
    def ok(self) -> bool:
        """True for ``[ok]`` / ``[ack]`` (or a bare ``ok``/``true``/``1`` reply)."""
        return self.status in ("ok", "ack")


def parse_reply(text: str, echo: tuple = ()) -> Reply:
    """Parse an RPC reply line.

    Parameters
    ----------
    text : str
        The reply line (``\\r\\n`` already stripped).
    echo : tuple of str
        Words the server echoes after ``[is]`` (e.g. ``("encs",)``); removed from ``values`` when present.
    """
    items = parse_bottle(text)
    if not items:
        raise YarpProtocolError("empty reply")
    status = ""
    last = items[-1]
    if isinstance(last, str) and str(last).lower() in STATUS_WORDS:
        status = str(last).lower()
        items = items[:-1]
    elif len(items) == 1 and (last is True or last == 1 or (isinstance(last, str) and last.lower() == "true")):
        status, items = "ok", []
    stamp = None
    for k, it in enumerate(items):
        if isinstance(it, str) and it == "tsta":
            rest = items[k + 1 : k + 3]
            stamp = tuple(rest) if len(rest) == 2 else None
            items = items[:k] + items[k + 3 :]
            break
    if items and isinstance(items[0], str) and items[0] == "is":
        items = items[1:]
        for word in echo:
            if items and isinstance(items[0], str) and items[0] == word:
                items = items[1:]
    return Reply(status, items, stamp, text)
