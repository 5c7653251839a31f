"""Quantities with units from design files, parsed by a small grammar (never evaluated).

pint's own string parser evaluates arithmetic: ``"10**10**10 N/m"`` hangs it,
``"(-1)**0.5 N/m"`` gives a complex number, ``"1,5 N/m"`` reads as 15 N/m. The
design files accept a number followed by units instead, and pint only looks up
unit names and combines the units:

.. code-block:: text

    quantity := number [unit]
    number   := [+-] digits [. digits] [e [+-] digits]  |  [+-] inf | nan   (checked later: finite)
    unit     := term (("*" | "/" | " ") term)*           left to right, as pint: N/m*s = (N/m) s
    term     := atom [("**" | "^") exponent]
    atom     := NAME | "1" | "(" unit ")"                NAME is a pint unit, with prefix (nm, uN, µs)
    exponent := [+-] decimal  |  "(" [+-] integer "/" integer ")"   with |exponent| <= 8

No arithmetic on the number (write ``1e10``, not ``10**10``), no exponent of
an exponent, at most 4 levels of parentheses, 120 characters. A comma is
refused with its own message (it is not a decimal separator here).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Any

import pint

from . import _schema
from ._params import DesignError

__all__ = ["parse_quantity", "parse_magnitude_unit", "MAX_QUANTITY_CHARS", "MAX_EXPONENT"]

#: Longest accepted quantity text.
MAX_QUANTITY_CHARS = 120
#: Largest accepted |exponent| of a unit (``s**0.5``, ``nN**2``, ``1/s**2`` need far less).
MAX_EXPONENT = 8
_MAX_DEPTH = 4

_NUMBER = re.compile(r"\s*([+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan))", re.IGNORECASE)
_TOKEN = re.compile(r"\s*(?:(?P<name>[^\W\d]\w*)|(?P<num>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+)"
                    r"|(?P<op>\*\*|\*|/|\^|\(|\)|[+-]))")


@lru_cache(maxsize=1)
def _ureg() -> pint.UnitRegistry:
    """pint's registry, built from its definition files on every start.

    Never with ``cache_folder``: pint's cache holds pickles (under
    ``$XDG_CACHE_HOME/pint`` for ``":auto:"``, outside nanofb's cache), and a
    planted pickle there ran its code on the next ``nanofb check``. Unpickling
    cannot be made safe, so the registry is parsed from pint's own text files.
    """
    return pint.UnitRegistry(cache_folder=None)


def _show(text: Any) -> str:
    """A short, one-line rendering of a raw value for an error message."""
    if isinstance(text, str):
        r = repr(text)
        return r if len(r) <= 50 else repr(text[:40]) + f"... ({len(text)} characters)"
    if isinstance(text, list):
        return "an array"
    if isinstance(text, dict):
        return "a table"
    if isinstance(text, int) and not isinstance(text, bool) and abs(text) >= 10**15:
        return f"an integer of {len(str(abs(text)))} digits"
    return repr(text)


class _Parser:
    """Recursive descent over the tokens of a unit expression; builds a pint Unit."""

    def __init__(self, text: str, ureg: pint.UnitRegistry):
        self.ureg = ureg
        self.tokens: list[tuple[str, str]] = []
        pos, n = 0, len(text)
        while pos < n:
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if m is None:
                raise ValueError(f"unexpected character {text[pos:].lstrip()[0]!r} in the units")
            kind = m.lastgroup or "op"
            self.tokens.append((kind, m.group(kind)))
            pos = m.end()
        self.i = 0

    def peek(self) -> tuple[str, str] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> tuple[str, str]:
        tok = self.peek()
        if tok is None:
            raise ValueError("the units end too early")
        self.i += 1
        return tok

    def parse(self) -> Any:
        unit = self.unit(0)
        if self.peek() is not None:
            raise ValueError(f"unexpected {self.peek()[1]!r} in the units")
        return unit

    def unit(self, depth: int) -> Any:
        result = self.term(depth)
        while (tok := self.peek()) is not None and tok != ("op", ")"):
            if tok in (("op", "*"), ("op", "/")):
                self.i += 1
                rhs = self.term(depth)
                result = result * rhs if tok[1] == "*" else result / rhs
            elif tok[0] in ("name", "num") or tok == ("op", "("):
                result = result * self.term(depth)  # juxtaposition multiplies, as in pint
            else:
                raise ValueError(f"unexpected {tok[1]!r} in the units")
        return result

    def term(self, depth: int) -> Any:
        base = self.atom(depth)
        tok = self.peek()
        if tok in (("op", "**"), ("op", "^")):
            self.i += 1
            base = base ** self.exponent()
            if self.peek() in (("op", "**"), ("op", "^")):
                raise ValueError("an exponent of an exponent is not accepted")
        return base

    def atom(self, depth: int) -> Any:
        kind, text = self.take()
        if kind == "name":
            return _unit_named(self.ureg, text)
        if kind == "num":
            if float(text) != 1.0:
                raise ValueError(f"a number ({text}) inside the units; only 1 is accepted (as in 1/s)")
            return self.ureg.dimensionless
        if text == "(":
            if depth + 1 > _MAX_DEPTH:
                raise ValueError(f"more than {_MAX_DEPTH} levels of parentheses")
            inner = self.unit(depth + 1)
            if self.peek() != ("op", ")"):
                raise ValueError("a '(' is not closed")
            self.i += 1
            return inner
        raise ValueError(f"unexpected {text!r} in the units")

    def exponent(self) -> float:
        sign = 1.0
        if self.peek() in (("op", "+"), ("op", "-")):
            sign = -1.0 if self.take()[1] == "-" else 1.0
        kind, text = self.take()
        if kind == "num":
            value = sign * float(text)
        elif text == "(":
            sgn = 1.0
            if self.peek() in (("op", "+"), ("op", "-")):
                sgn = -1.0 if self.take()[1] == "-" else 1.0
            num = self.take()
            if num[0] != "num":
                raise ValueError("an exponent must be a number such as 2, 0.5 or (1/2)")
            value = sgn * float(num[1])
            if self.peek() == ("op", "/"):
                self.i += 1
                den = self.take()
                if den[0] != "num" or float(den[1]) == 0:
                    raise ValueError("an exponent must be a number such as 2, 0.5 or (1/2)")
                value /= float(den[1])
            if self.take() != ("op", ")"):
                raise ValueError("a '(' is not closed")
            value *= sign
        else:
            raise ValueError("an exponent must be a number such as 2, 0.5 or (1/2)")
        if not abs(value) <= MAX_EXPONENT:
            raise ValueError(f"exponent {value:g} outside [-{MAX_EXPONENT}, {MAX_EXPONENT}]")
        return value


@lru_cache(maxsize=512)
def _unit_named(ureg: pint.UnitRegistry, name: str) -> Any:
    try:
        return ureg.Unit(name)
    except Exception:  # pint raises UndefinedUnitError, AttributeError, ... for unknown names
        raise ValueError(f"unknown unit {name!r}") from None


@lru_cache(maxsize=512)
def _units_of(text: str) -> Any:
    ureg = _ureg()
    if text.strip() == "":
        return ureg.dimensionless
    return _Parser(text, ureg).parse()


def parse_magnitude_unit(text: str) -> tuple[float, Any]:
    """Split a quantity string into its number and its pint unit (see the module notes).

    Raises
    ------
    ValueError
        With a one-line reason; the text is never evaluated.
    """
    if len(text) > MAX_QUANTITY_CHARS:
        raise ValueError(f"longer than {MAX_QUANTITY_CHARS} characters")
    if "," in text:
        raise ValueError("',' is not a decimal separator: write 1.5, not 1,5 (and no thousands separator)")
    m = _NUMBER.match(text)
    if m is None:
        raise ValueError("expected a number followed by units, e.g. \"1.5 nm\"")
    rest = text[m.end():].lstrip()
    if rest.startswith(("**", "^")):
        raise ValueError("no arithmetic on the number: write it as 1e10, not 10**10")
    if rest.startswith("*") and not rest.startswith("**"):
        rest = rest[1:]  # "5e-11*kg" as pint writes it
    number = float(m.group(1))  # a decimal literal: inf when too large, never an exception
    try:
        return number, _units_of(rest)
    except ValueError:
        raise
    except Exception as exc:  # pint's unit arithmetic (offset units, ...) raises its own types
        raise ValueError(f"bad units ({type(exc).__name__})") from None


def _kind(units: Any) -> str:
    """``level`` (a logarithmic unit: dB, Np), ``angle`` (rad, deg, turn) or ``ratio`` (1, percent)."""
    q1, q2 = (float(_ureg().Quantity(n, units).to_root_units().magnitude) for n in (1.0, 2.0))
    if not math.isclose(q2, 2.0 * q1, rel_tol=1e-12):
        return "level"
    return "angle" if _ureg().Quantity(1.0, units).to_root_units().units == _ureg().Unit("rad") else "ratio"


def _same_kind(units: Any, want: Any, unit: str, key: str, text: Any) -> None:
    """Refuse a dimensionless unit of another kind than the key's: pint converts them all into each
    other (``"30"`` is 1719 deg, ``"6 dB"`` is the power ratio 3.98, ``"1 dB"`` is 72 deg).

    A level converts to nothing else: pint's dB is a power level (10 log10), an amplitude margin in dB
    is 20 log10 of its ratio. A key in ``rad`` keeps pint's radian = 1 and accepts a plain number.
    """
    have, need = _kind(units), _kind(want)
    if need == "level" and units != want:
        raise DesignError(key, f"expected a level in {unit}, e.g. \"6 {unit}\" (20 log10 of an amplitude "
                               f"ratio), got {_show(text)}")
    if have != need and not (unit == "rad" and have == "ratio"):
        example = {"angle": f"\"30 {unit}\"", "ratio": "a plain number such as \"0.5\""}.get(need, unit)
        raise DesignError(key, f"expected {'an' if need == 'angle' else 'a'} {need}, e.g. {example}; "
                               f"{_show(text)} is {'an' if have == 'angle' else 'a'} {have}")


def parse_quantity(text: Any, unit: str, key: str) -> float:
    """A quantity (a string with units; a bare number only if 0 or dimensionless) in ``unit``.

    Parameters
    ----------
    text : str, int or float
        The raw value from the file, e.g. ``"0.25 nm"``.
    unit : str
        The internal unit to convert to.
    key : str
        Named in errors (``"plant.a"``).

    Returns
    -------
    float
        Finite value in ``unit``.

    Raises
    ------
    DesignError
        One line naming ``key``: not a quantity, unknown unit, wrong dimension,
        not finite.
    """
    ureg = _ureg()
    eg = _schema.shown_unit(key, unit)  # the design-file spelling (N/m for k_x), the same number
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise DesignError(key, f"expected a string with units such as \"1 {eg}\", got {_show(text)}")
    if isinstance(text, int | float):
        if unit not in ("1", "rad") and text != 0:
            shown = repr(text) if abs(text) < 1e15 else "1.5"
            raise DesignError(key, f"a bare number needs units, write e.g. \"{shown} {eg}\"")
        try:
            value = float(text)
        except OverflowError:
            raise DesignError(key, f"{_show(text)} is too large for a double") from None
    else:
        try:
            number, units = parse_magnitude_unit(text)
        except ValueError as exc:
            raise DesignError(key, f"cannot parse quantity {_show(text)}: {exc}") from None
        want = ureg.Unit(unit)
        if units.dimensionality != want.dimensionality:
            if units.dimensionless:
                raise DesignError(key, f"a bare number needs units, write e.g. \"{number:g} {eg}\"")
            raise DesignError(
                key, f"wrong dimension: {_show(text)} is {units.dimensionality}, "
                f"expected {want.dimensionality} (e.g. {eg})")
        if want.dimensionless:
            _same_kind(units, want, unit, key, text)
        if not math.isfinite(number):
            raise DesignError(key, f"must be finite, got {_show(text)}")
        try:
            value = float(ureg.Quantity(number, units).to(want).magnitude)
        except (OverflowError, ArithmeticError):
            value = math.inf
        if not math.isfinite(value):
            raise DesignError(key, f"{_show(text)} is outside the range of a double in {unit}")
        if value == 0 and number != 0:
            raise DesignError(key, f"{_show(text)} underflows to 0 in {unit}")
    if not math.isfinite(value):
        raise DesignError(key, f"must be finite, got {_show(text)}")
    return value
