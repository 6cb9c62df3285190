"""What a numeric flag accepts, declared where the flag is defined, and the one-line errors
of the command line.

A numeric flag takes a :class:`Number` as its argparse ``type``: the value is parsed and
checked as itself (``--dx`` positive and finite, ``--t-end`` non-negative, ``--threads`` a
whole number ≥ 0 …) while the command line is read, before a preset, a size or a budget is
derived from it. The same declaration checks values that do not come through argparse
(``run_scene(dx=…)``, a sweep's ``--param``, a scene file's ``[parameters]``):
:func:`check_namespace`, :meth:`Number.check`. :class:`Parser` turns every argparse error
into one ``hpm-rs: error:`` line and exit code 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from typing import Any, NoReturn, Union

from .util import error

__all__ = [
    "COUNT",
    "FINITE",
    "NON_NEGATIVE",
    "POSITIVE",
    "THREADS",
    "WHOLE",
    "Number",
    "Parser",
    "check_namespace",
    "numeric_actions",
]

Value = Union[int, float]


@dataclass(frozen=True)
class Number:
    """A numeric flag's kind (``float`` or ``int``) and its valid range: above ``low``
    (``strict``) or from it, up to ``high``; a float is always finite. Called on the
    command line's text (argparse's ``type``), it returns the value or raises
    ``argparse.ArgumentTypeError`` with what the flag accepts."""

    kind: type = float
    low: float | None = None
    strict: bool = False
    high: float | None = None
    note: str = ""
    """What a special value means, shown in the error (``0: all cores``)."""

    def describe(self) -> str:
        """What the flag accepts, as in "must be …"."""
        if self.kind is int:
            if self.low == 1 and self.high is None:
                text = "a positive whole number"
            elif self.low == 0 and self.high is None:
                text = "a non-negative whole number"
            else:
                text = "a whole number" + self._range()
        elif self.low == 0 and self.high is None:
            text = "a positive finite number" if self.strict else "a non-negative finite number"
        else:
            text = "a finite number" + self._range()
        return f"{text} ({self.note})" if self.note else text

    def _range(self) -> str:
        low, high = self.low, self.high
        if low is not None and high is not None:
            return f" from {low:g} to {high:g}"
        if low is not None:
            return f" {'above' if self.strict else 'of at least'} {low:g}"
        if high is not None:
            return f" of at most {high:g}"
        return ""

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (a number, not text) is valid for the flag."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.kind is int and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.strict else value < self.low):
            return False
        return self.high is None or value <= self.high

    def parse(self, text: str) -> Value | None:
        """The command line's ``text`` as the flag's kind, or ``None`` if it is not one."""
        try:
            return int(text) if self.kind is int else float(text)
        except (TypeError, ValueError):
            return None

    def problem(self, value: Any) -> str | None:
        """``"must be …, got …"`` for an invalid value, ``None`` for a valid one."""
        if self.accepts(value):
            return None
        shown = value if isinstance(value, (int, float)) and not isinstance(value, bool) else None
        return f"must be {self.describe()}, got {shown if shown is not None else repr(value)}"

    def check(self, name: str, value: Any) -> Value:
        """``value`` if valid, else ``ValueError`` naming ``name`` (the flag or field)."""
        problem = self.problem(value)
        if problem is not None:
            raise ValueError(f"{name} {problem}")
        return float(value) if self.kind is float else int(value)

    def __call__(self, text: str) -> Value:
        value = self.parse(text)
        if value is None or not self.accepts(value):
            shown = text if value is not None else repr(text)
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {shown}")
        return value


POSITIVE = Number(float, 0.0, strict=True)
"""Finite and above 0: spacings, lengths, steps, tolerances."""
NON_NEGATIVE = Number(float, 0.0)
"""Finite and at least 0, where 0 means something (an end time, "off")."""
FINITE = Number(float)
"""Any finite number (a signed amplitude or angular velocity)."""
COUNT = Number(int, 1)
"""A whole number ≥ 1."""
WHOLE = Number(int, 0)
"""A whole number ≥ 0, where 0 means something ("off", "only at the end")."""
THREADS = Number(int, 0, note="0: all cores")
"""Worker threads (``--threads``)."""


def numeric_actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The parser's flags whose values are checked by a :class:`Number`."""
    return [a for a in parser._actions if a.option_strings and isinstance(a.type, Number)]


def check_namespace(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Checks every numeric flag's value in ``args`` (set by a script or a sweep, not
    parsed) as the command line would; raises ``ValueError`` naming the first bad flag.
    ``None`` is a flag left at a default that the scene fills in."""
    for action in numeric_actions(parser):
        value = getattr(args, action.dest, None)
        if value is not None:
            assert isinstance(action.type, Number)
            setattr(args, action.dest, action.type.check(action.option_strings[0], value))


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one ``hpm-rs: error:`` line naming the flag
    (``--dx must be a positive finite number, got '0'``), with exit code 2."""

    def error(self, message: str) -> NoReturn:
        head, sep, rest = message.partition(": ")
        if sep and head.startswith("argument "):
            flag = head[len("argument ") :].split("/")[0]
            message = f"{flag} {rest}" if rest.startswith("must be") else f"{flag}: {rest}"
            if not rest.startswith("must be"):
                message += f" ({self.prog} --help lists the flags)"
        else:
            message += f" ({self.prog} --help lists the flags)"
        error(message)
        sys.exit(2)
