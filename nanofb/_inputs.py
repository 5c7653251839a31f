"""Inputs shared by the command line, the tuner and the report: designs, gain axes, margin, travel.

* :func:`resolve_design` -- a design file path or ``preset:NAME`` (the one place
  a preset name is looked up, through :func:`nanofb.preset`).
* :data:`GAIN_AXES` -- the controller parameters a user may sweep, tune or
  design: their units, default ranges and spacing, and what values they admit.
* :func:`parse_axis` -- the one parser of ``KEY:MIN:MAX:N`` (region, sampled region and sweep
  axes, driven by :mod:`nanofb._schema`); :func:`parse_margin`, :func:`parse_travel` -- the text
  and number forms of the other inputs.

Every problem raises :class:`InputError` naming the keyword argument (or the
option the caller passed as ``option``); the CLI maps keyword names to its
flags (``nanofb.cli``), so the library never names a command-line flag.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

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
    "AxisText",
    "REGION_AXIS_UNITS",
    "SAMPLED_AXIS_UNITS",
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


class AxisText(NamedTuple):
    """A parsed ``KEY:MIN:MAX:N``: the key as given, the bounds in its internal unit, the count."""

    key: str
    lo: float
    hi: float
    n: int


#: The axes of a continuous stability region (``nanofb region``), with their internal units.
REGION_AXIS_UNITS: dict[str, str] = {name: _schema.UNITS[name] for name in _schema.REGION_AXES}
#: The axes of a sampled-loop stability region (``nanofb region --sampled``), with their internal units.
SAMPLED_AXIS_UNITS: dict[str, str] = {name: _schema.UNITS[name] for name in _schema.SAMPLED_AXES}


def parse_axis(text: str, option: str = "axis", *, keys: Mapping[str, str] | None = None,
               n_min: int = 2, n_max: int | None = 4000, check_sign: bool = True,
               form: str = "NAME:MIN:MAX:N") -> AxisText:
    """Parse ``KEY:MIN:MAX:N`` (e.g. ``k_x:1:3000:240``, ``plant.F_f2:0 nN:15 nN:4``): the one parser.

    Parameters
    ----------
    text : str
        The axis. MIN and MAX are plain numbers in the key's internal unit (the design-file unit:
        N/m for ``k_x``) or quantities with units (``0.1 ms``), checked for dimension.
    option : str
        The keyword argument (or flag) every error names.
    keys : mapping of str to str, optional
        The keys accepted, with their internal units: default the region axes
        (:data:`REGION_AXIS_UNITS`); :data:`SAMPLED_AXIS_UNITS` adds ``Ts``;
        :data:`nanofb.sweep.SWEEP_KEYS` names ``section.name``. All come from :mod:`nanofb._schema`.
    n_min, n_max : int
        Allowed number of values (``n_max=None``: no upper limit). ``N = 1`` needs ``MIN = MAX``.
    check_sign : bool
        Refuse a MIN that the key's sign rule (:mod:`nanofb._schema`) does not admit.
    form : str
        How the axis is spelt in the messages (``NAME:MIN:MAX:N`` or ``KEY:MIN:MAX:N``).

    Returns
    -------
    AxisText
        ``(key, lo, hi, n)``, a named tuple.

    Raises
    ------
    InputError
        Naming ``option``: wrong form, unknown key, a bound that is not a number or quantity of the
        key's dimension, a non-finite or empty range, a MIN the key does not admit, or ``N`` out
        of range.
    """
    keys = REGION_AXIS_UNITS if keys is None else keys
    parts = text.split(":")
    if len(parts) != 4:
        raise InputError(option, f"expected {form}, got {text!r}")
    key, lo, hi, n = (p.strip() for p in parts)
    if key not in keys:
        sec = key.split(".", 1)[0] + "." if "." in key else None
        known = [k for k in keys if sec and k.startswith(sec)] or list(keys)
        raise InputError(option, f"unknown axis {key!r}; choose one of {', '.join(known)}")
    try:
        n_i = int(n)
    except ValueError:
        raise InputError(option, f"N must be an integer, got {n!r}") from None
    lo_f, hi_f = (_axis_bound(b, keys[key], key, text, option) for b in (lo, hi))
    if not (math.isfinite(lo_f) and math.isfinite(hi_f)):
        raise InputError(option, f"{key}: bounds must be finite, got {text!r}")
    if n_i < n_min or n_max is not None and n_i > n_max:
        limit = f"an integer >= {n_min}" if n_max is None else f"between {n_min} and {n_max}"
        raise InputError(option, f"N must be {limit}, got {n_i}")
    if n_i == 1 and lo_f != hi_f:
        raise InputError(option, f"{key}: N = 1 needs MIN = MAX, got {lo_f:g} and {hi_f:g}")
    if n_i > 1 and not lo_f < hi_f:
        raise InputError(option, f"{key}: empty range: MIN < MAX needed for N = {n_i}, "
                         f"got {lo_f:g} and {hi_f:g}")
    name = key.rsplit(".", 1)[-1]
    found = _schema.alias(name)
    sign = found[1].sign if found else _schema.key(name).sign if name in _schema.UNITS else "any"
    if check_sign and (sign == "positive" and not lo_f > 0 or sign == "nonnegative" and not lo_f >= 0):
        raise InputError(option, f"{key} must be {'> 0' if sign == 'positive' else '>= 0'}, got MIN = {lo}")
    return AxisText(key, lo_f, hi_f, n_i)


def _axis_bound(text: str, unit: str, key: str, axis: str, option: str) -> float:
    """A bound of an axis: a plain number (in ``unit``) or a quantity with units."""
    try:
        return float(text)
    except ValueError:
        pass
    try:
        return parse_quantity(text, unit, key)
    except DesignError as exc:
        raise InputError(option, f"{key}: MIN and MAX must be numbers or quantities with units, got "
                         f"{axis!r} ({exc.problem})") from None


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
