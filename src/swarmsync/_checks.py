"""Checks of option values, for the ``__post_init__`` of the frozen options dataclasses.

A wrong setting is refused when the options are made, with one :class:`ValueError` that names
the option (``TimingOptions.ramp``), the values it may take and the value given; it is never
met later as a solver's failure, a hang, or an error that blames the scenario.  Each class
states its fields' ranges as one table of rules::

    check(self, ramp=real(1.0, 5.0), max_pieces=whole(1, 500), decompose=flag())
"""

from __future__ import annotations

import math
from collections.abc import Callable
from numbers import Integral, Real
from os import PathLike
from types import UnionType
from typing import Any

#: A rule: checks the value of the option named by its first argument, raises ValueError.
Rule = Callable[[str, Any], None]


def check(options: object, **rules: Rule) -> None:
    """Apply ``rules`` (by field name, in order) to the fields of ``options``.

    Raises
    ------
    ValueError
        At the first field that breaks its rule, naming it as ``Class.field``.
    """
    owner = type(options).__name__
    for name, rule in rules.items():
        rule(f"{owner}.{name}", getattr(options, name))


def refuse(name: str, what: str, value: Any, why: str = "") -> ValueError:
    """The error for option ``name``: it must be ``what`` (because ``why``), not ``value``."""
    because = f" ({why})" if why else ""
    return ValueError(f"{name} must be {what}{because}, got {value!r}")


def _interval(lo: float, hi: float, above: bool, infinite: bool) -> str:
    """``"a number in (0, 1]"``, ``"a finite number >= 0"``, ``"a number > 0 or math.inf"``."""
    if hi == math.inf:
        bound = f"{'>' if above else '>='} {lo:g}"
        return f"a number {bound} or math.inf" if infinite else f"a finite number {bound}"
    return f"a number in {'(' if above else '['}{lo:g}, {hi:g}]"


def real(lo: float = -math.inf, hi: float = math.inf, *, above: bool = False,
         infinite: bool = False, why: str = "") -> Rule:
    """A real number (not a bool) in ``[lo, hi]``, or ``(lo, hi]`` when ``above``; finite,
    unless ``infinite`` (then ``math.inf`` is allowed too, with ``hi`` infinite)."""
    what = _interval(lo, hi, above, infinite)

    def rule(name: str, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, Real):
            raise refuse(name, what, value, why)
        v = float(value)
        inside = (lo < v if above else lo <= v) and v <= hi
        if not inside or not (math.isfinite(v) or (infinite and v == math.inf)):
            raise refuse(name, what, value, why)

    return rule


def positive(hi: float = math.inf, *, infinite: bool = False, why: str = "") -> Rule:
    """A real number > 0 (and <= ``hi``)."""
    return real(0.0, hi, above=True, infinite=infinite, why=why)


def whole(lo: int, hi: int | None = None, *, optional: bool = False, why: str = "") -> Rule:
    """An integer (not a bool, not a float) in ``[lo, hi]``; ``None`` too when ``optional``."""
    what = f"an integer in [{lo}, {hi}]" if hi is not None else f"an integer >= {lo}"
    if optional:
        what += " or None"

    def rule(name: str, value: Any) -> None:
        if value is None and optional:
            return
        if isinstance(value, bool) or not isinstance(value, Integral):
            raise refuse(name, what, value, why)
        if not (lo <= int(value) and (hi is None or int(value) <= hi)):
            raise refuse(name, what, value, why)

    return rule


def flag() -> Rule:
    """``True`` or ``False`` (not 0, 1 or a string)."""
    def rule(name: str, value: Any) -> None:
        if not isinstance(value, bool):
            raise refuse(name, "True or False", value)

    return rule


def one_of(*choices: str) -> Rule:
    """One of the strings ``choices``."""
    what = "one of " + ", ".join(repr(c) for c in choices)

    def rule(name: str, value: Any) -> None:
        if not isinstance(value, str) or value not in choices:
            raise refuse(name, what, value)

    return rule


def instance(cls: type) -> Rule:
    """An instance of ``cls`` (nested options)."""
    def rule(name: str, value: Any) -> None:
        if not isinstance(value, cls):
            raise refuse(name, f"a {cls.__name__}", value)

    return rule


def argument(func: str, name: str, value: Any, cls: type | UnionType, what: str) -> None:
    """Refuse argument ``name`` of ``func`` unless it is a ``cls`` (``what`` says which and
    where one comes from).

    Raises
    ------
    TypeError
        Naming the argument, what it takes and the type given (a path, with how to read it).
    """
    if isinstance(value, cls):
        return
    got = type(value).__name__
    if isinstance(value, str | PathLike):
        got += f" {str(value)!r} (a path: read the file first)"
    raise TypeError(f"{func}() takes {what} as {name}, got {got}")
