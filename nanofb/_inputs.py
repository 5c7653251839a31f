"""Inputs shared by the command line, the tuner and the report: designs, gain axes, margin, travel.

* :func:`resolve_design` -- a design file path or ``preset:NAME`` (the one place
  a preset name is looked up, through :func:`nanofb.preset`).
* :data:`GAIN_AXES` -- the controller parameters a user may sweep, tune or
  design: their units, default ranges and spacing, and what values they admit.
* :func:`parse_axis`, :func:`parse_margin`, :func:`parse_travel` -- the text and
  number forms of those inputs.

Every problem raises :class:`InputError` naming the keyword argument (or the
option the caller passed as ``option``); the CLI maps keyword names to its
flags (``nanofb.cli``), so the library never names a command-line flag.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _schema
from ._design_file import load_design, parse_quantity
from ._params import Design, DesignError, as_internal, is_quantity
from ._presets import preset

__all__ = [
    "InputError",
    "PRESET_PREFIX",
    "resolve_design",
    "GainAxis",
    "GAIN_AXES",
    "parse_axis",
    "parse_bounds",
    "parse_margin",
    "parse_travel",
]

#: Prefix that names a built-in preset instead of a file (``preset:paper-feedback``).
PRESET_PREFIX = "preset:"


class InputError(DesignError):
    """Unusable input: ``option`` (a keyword argument, or the option a caller names) and the problem.

    ``str(err)`` is one line, ``"option: problem"``. A subclass of
    :class:`~nanofb.DesignError`, so callers that report design errors report these too.
    """

    def __init__(self, option: str, problem: str):
        super().__init__(option, problem)

    @property
    def option(self) -> str:
        """The keyword argument (or option) at fault."""
        return self.key


def resolve_design(arg: str | os.PathLike[str] | Design) -> Design:
    """A design from a file path, ``preset:NAME`` or a :class:`~nanofb.Design` (returned as is).

    Raises
    ------
    DesignError
        Unknown preset, or an unreadable or invalid file (naming file, key and problem).
    """
    if isinstance(arg, Design):
        return arg
    if isinstance(arg, str) and arg.startswith(PRESET_PREFIX):
        return preset(arg[len(PRESET_PREFIX):])
    return load_design(arg)


@dataclass(frozen=True)
class GainAxis:
    """A controller parameter that may be swept, tuned or designed.

    Parameters
    ----------
    name : str
        Controller field (``k_x``, ``k_I``, ``T``, ``gamma_ft``).
    unit : str
        Unit shown; the internal number equals the value in this unit.
    lo, hi : float
        Default range (tuner sliders, region panel); spans decades.
    log : bool
        Geometric spacing by default.
    positive : bool
        Values must be > 0 (else >= 0).
    tex : str
        Axis label in matplotlib's mathtext (default ``$name$``).
    """

    name: str
    unit: str
    lo: float
    hi: float
    log: bool = True
    positive: bool = False
    tex: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ValueError(f"axis {self.name}: need finite lo < hi, got {self.lo!r}, {self.hi!r}")
        if not self.tex:
            object.__setattr__(self, "tex", f"${self.name}$")

    @property
    def rule(self) -> str:
        """``"> 0"`` or ``">= 0"``."""
        return "> 0" if self.positive else ">= 0"

    def admits(self, value: ArrayLike) -> bool:
        """Whether every value is allowed (finite and ``> 0`` or ``>= 0``)."""
        a = np.asarray(value, dtype=float)
        return bool(np.all(np.isfinite(a)) and (np.all(a > 0) if self.positive else np.all(a >= 0)))

    def check(self, value: ArrayLike, option: str | None = None) -> None:
        """Raise :class:`InputError` (naming ``option``, default the axis) unless :meth:`admits`."""
        if not self.admits(value):
            raise InputError(option or self.name, f"values must be {self.rule}")


#: The gain axes by name, in their usual order (``k_x``, ``k_I``, ``T``, ``gamma_ft``): the region
#: axes of :mod:`nanofb._schema`, with their file units, spans and sign rules. Every default range
#: spans several decades (the paper's nominal bound on ``k_I`` is 4e10 N/(m*s) while its example
#: uses 1), so all four are logarithmic.
GAIN_AXES: dict[str, GainAxis] = {
    k.name: GainAxis(k.name, k.file_unit, *k.span, positive=k.sign == "positive", tex=k.tex)
    for k in _schema.KEYS if "region" in k.axes and k.span is not None
}


def parse_axis(text: str, option: str = "axis") -> tuple[str, float, float, int]:
    """Parse ``NAME:MIN:MAX:N`` (e.g. ``k_x:1:3000:240``) into ``(name, min, max, n)``.

    Raises
    ------
    InputError
        Naming ``option``: wrong form, unknown axis, non-finite or reversed range, a
        minimum the axis does not admit, or ``N`` outside ``[2, 4000]``.
    """
    parts = text.split(":")
    if len(parts) != 4:
        raise InputError(option, f"expected NAME:MIN:MAX:N, got {text!r}")
    name, lo, hi, n = parts
    if name not in GAIN_AXES:
        raise InputError(option, f"unknown axis {name!r}; choose one of {', '.join(GAIN_AXES)}")
    try:
        lo_f, hi_f, n_i = float(lo), float(hi), int(n)
    except ValueError:
        raise InputError(option, f"MIN and MAX must be numbers and N an integer, got {text!r}") from None
    if not (math.isfinite(lo_f) and math.isfinite(hi_f)) or not lo_f < hi_f:
        raise InputError(option, f"need finite MIN < MAX, got {text!r}")
    if not GAIN_AXES[name].admits(lo_f):
        raise InputError(option, f"{name} must be {GAIN_AXES[name].rule}, got MIN = {lo}")
    if not 2 <= n_i <= 4000:
        raise InputError(option, f"N must be between 2 and 4000, got {n_i}")
    return name, lo_f, hi_f, n_i


def parse_bounds(text: str, option: str = "bounds") -> tuple[str, tuple[float, float]]:
    """Parse ``NAME:MIN:MAX`` (search bounds of one gain) into ``(name, (min, max))``.

    The name and range are checked by the search itself; this checks the form.
    """
    parts = text.split(":")
    if len(parts) != 3:
        raise InputError(option, f"expected NAME:MIN:MAX, got {text!r}")
    try:
        return parts[0], (float(parts[1]), float(parts[2]))
    except ValueError:
        raise InputError(option, f"MIN and MAX must be numbers, got {text!r}") from None


def parse_margin(value: object, option: str = "margin") -> float:
    """The ``"<<"`` factor: a finite number >= 1 (raises :class:`InputError` naming ``option``)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 1:
        raise InputError(option, f"must be a finite number >= 1, got {value!r}")
    return float(value)


def parse_travel(value: Any, option: str = "travel") -> float | None:
    """A travel [nm] from a length with units (``"60 nm"``, a pint Quantity) or a number in nm.

    ``None`` passes through.

    Raises
    ------
    InputError
        Naming ``option``: not a length, not finite, or negative.
    """
    if value is None:
        return None
    if is_quantity(value):
        try:
            value = as_internal(value, "nm", option)
        except DesignError as exc:
            raise InputError(option, exc.problem) from None
    if isinstance(value, str):
        try:
            nm = parse_quantity(value, "nm", option)
        except DesignError as exc:
            raise InputError(option, exc.problem) from None
    elif isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(option, f"must be a finite length >= 0, got {value!r}")
    else:
        nm = float(value)
    if nm < 0:
        raise InputError(option, f"must be a finite length >= 0, got {value!r}")
    return nm
