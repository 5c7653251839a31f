"""Sweep axes: a design-file key and its grid values, in the key's internal unit.

The internal unit and the design-file unit (:data:`nanofb._schema.FILE_UNITS`: ``N/m`` for
``k_x``, ``N/(m*s)`` for ``k_I``) carry the same number, so an axis is labelled, tabulated and
written in the design-file unit, one spelling per unit, with no conversion.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import _schema
from .._inputs import parse_axis as read_axis
from .._params import Design, DesignError, Uncertainty

__all__ = ["SweepAxis", "parse_axis", "with_value", "key_unit", "file_unit", "cf_units", "cf_comment",
           "SWEEP_KEYS"]

#: Every key a sweep may vary (``section.name``, as in design files), with its internal unit: the
#: quantities of :mod:`nanofb._schema` and their aliases (a choice or boolean is no axis).
SWEEP_KEYS: dict[str, str] = _schema.SWEEP_KEYS


def key_unit(key: str) -> str:
    """Internal unit of a sweep key (raises DesignError for an unknown key)."""
    if key not in SWEEP_KEYS:
        sec = key.split(".", 1)[0]
        known = [k for k in SWEEP_KEYS if k.startswith(sec + ".")] or list(SWEEP_KEYS)
        raise DesignError(key, f"unknown design key; accepted: {', '.join(known)}")
    return SWEEP_KEYS[key]


def file_unit(key: str) -> str:
    """Design-file unit of a sweep key (:data:`nanofb._schema.FILE_UNITS`): the same number as internal."""
    key_unit(key)
    return _schema.FILE_UNITS[key.split(".", 1)[1]]


#: A power that is not an integer (``s**0.5``, ``Hz**0.5``): UDUNITS-2 has none (it reads
#: ``s**0.5`` as ``s**0 . 5`` = 5).
_FRACTIONAL_POWER = re.compile(r"(\*\*|\^)\s*-?\d*\.")


def cf_units(unit: str) -> str | None:
    """``unit`` as a netCDF ``units`` attribute, or ``None`` where UDUNITS-2 cannot write it.

    The design-file spellings (``N/m``, ``N/(m*s)``, ``nN**2*s``, ``1/s``, ``rad``, ``1``) are
    UDUNITS-2 syntax as they stand; a fractional power (the noise amplitudes ``nN*s**0.5``,
    ``nN/Hz**0.5``) is not expressible in UDUNITS-2, and such an axis gets no ``units`` attribute
    (its unit stays in ``design_file_unit``) rather than one that parses to a wrong unit. The margins'
    ``dB`` (a logarithmic ratio) has no UDUNITS-2 unit either; ``deg`` is spelled ``degree`` there.
    """
    if _FRACTIONAL_POWER.search(unit) or unit in _NOT_UDUNITS:
        return None
    return _UDUNITS_SPELLING.get(unit, unit)


#: Design-file units without a UDUNITS-2 unit, with the reason the axis' comment gives.
_NOT_UDUNITS = {"dB": "UDUNITS-2 has no decibel (a logarithmic ratio)"}
#: Design-file units that UDUNITS-2 spells otherwise.
_UDUNITS_SPELLING = {"deg": "degree"}


def cf_comment(unit: str) -> str:
    """Why an axis in ``unit`` has no netCDF ``units`` attribute (when :func:`cf_units` gives none)."""
    return f"no units attribute: {_NOT_UDUNITS.get(unit, 'UDUNITS-2 has no fractional power')} ({unit})"


def _field(key: str) -> tuple[str, str]:
    """(section, dataclass field) that ``key`` sets (an alias its key's: ``sqrt_D_xi`` sets ``D_xi``)."""
    sec, name = key.split(".", 1)
    found = _schema.alias(name)
    return sec, name if found is None else found[0].name


@dataclass(frozen=True)
class SweepAxis:
    """One swept design key and its values.

    Parameters
    ----------
    key : str
        A design-file key ``section.name`` (:data:`SWEEP_KEYS`: any key ``nanofb check`` accepts,
        e.g. ``controller.k_x``, ``controller.Ts``, ``plant.D_xi``, ``plant.F_f2``).
    values : sequence of float
        Strictly increasing values in the key's internal unit, which is the same number as its
        design-file unit (the README's design-file table: N/m for ``k_x``, N/(m*s) for ``k_I``).
    log : bool
        Geometric spacing (only how the axis is drawn and recorded; the values are as given).
    """

    key: str
    values: tuple[float, ...]
    log: bool = False

    def __post_init__(self) -> None:
        key_unit(self.key)
        try:
            vals = tuple(float(v) for v in np.atleast_1d(np.asarray(self.values, dtype=float)))
        except (TypeError, ValueError):
            raise DesignError(self.key, "values must be numbers") from None
        if not vals:
            raise DesignError(self.key, "needs at least one value")
        if not all(math.isfinite(v) for v in vals):
            raise DesignError(self.key, "values must be finite")
        if any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
            raise DesignError(self.key, "values must be strictly increasing")
        if self.log and vals[0] <= 0:
            raise DesignError(self.key, f"log spacing needs values > 0, got {vals[0]:g}")
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "log", bool(self.log))

    @classmethod
    def range(cls, key: str, lo: float, hi: float, n: int, *, log: bool = False) -> SweepAxis:
        """``n`` values from ``lo`` to ``hi`` (``n = 1``: ``lo``, which must equal ``hi``).

        Raises
        ------
        DesignError
            For ``n < 1``, an empty range (``lo >= hi`` with ``n > 1``, ``lo != hi`` with ``n = 1``)
            or a non-positive bound with ``log``.
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise DesignError(key, f"N must be an integer >= 1, got {n!r}")
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise DesignError(key, f"bounds must be finite, got {lo:g} and {hi:g}")
        if n > 1 and not lo < hi:
            raise DesignError(key, f"empty range: MIN < MAX needed for N = {n}, got {lo:g} and {hi:g}")
        if n == 1 and lo != hi:
            raise DesignError(key, f"N = 1 needs MIN = MAX, got {lo:g} and {hi:g}")
        if log and not lo > 0:
            raise DesignError(key, f"log spacing needs MIN > 0, got {lo:g}")
        vals = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
        return cls(key, tuple(vals), log)

    @property
    def unit(self) -> str:
        """Unit of the values as the design file writes it (``N/m`` for ``k_x``; same number as internal)."""
        return file_unit(self.key)

    @property
    def internal_unit(self) -> str:
        """Internal unit of the values (``nN/nm`` for ``k_x``)."""
        return SWEEP_KEYS[self.key]

    @property
    def field(self) -> tuple[str, str]:
        """(section, parameter) the axis sets."""
        return _field(self.key)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"key": self.key, "unit": self.unit, "log": self.log, "values": list(self.values)}


def parse_axis(text: str, *, log: bool = False, option: str = "--x") -> SweepAxis:
    """Parse ``KEY:MIN:MAX:N``; MIN and MAX are numbers in the key's internal unit or pint strings.

    The text is read by :func:`nanofb._inputs.parse_axis` (the one parser of axes) over
    :data:`SWEEP_KEYS`, with ``N >= 1`` and no sign check (a cell whose value makes an invalid
    design records the reason).

    Raises
    ------
    DesignError
        Keyed by ``option``, naming the problem.
    """
    key, lo, hi, n = read_axis(text, option, keys=SWEEP_KEYS, n_min=1, n_max=None, check_sign=False,
                               form="KEY:MIN:MAX:N")
    try:
        return SweepAxis.range(key, lo, hi, n, log=log)
    except DesignError as exc:
        raise DesignError(option, f"{key}: {exc.problem}") from None


def with_value(design: Design, key: str, value: float) -> Design:
    """Copy of ``design`` with ``key`` set to ``value`` (internal unit).

    Controller keys go through :meth:`Design.with_gains` (a new ``T`` keeps ``T/Ts`` when ``Ts``
    is explicit); an alias sets its key as a design file does (``sqrt_D_xi`` / ``sqrt_D_eta`` set
    ``D = value**2``, squared on the decimal that prints ``value``); an ``uncertainty`` key on a
    design without that section adds one. The copy validates itself.

    Raises
    ------
    DesignError
        When the value makes an invalid design (e.g. ``controller.k_x: must be >= 0``).
    """
    sec, name = _field(key)
    value = float(value)
    found = _schema.alias(key.split(".", 1)[1])
    if found is not None:
        alt = found[1]
        if alt.sign == "nonnegative" and value < 0 or alt.sign == "positive" and not value > 0:
            raise DesignError(key, f"must be {'>= 0' if alt.sign == 'nonnegative' else '> 0'}, got {value:g}")
        value = alt.to_base(value, design.values())
    if sec == "controller":
        return design.with_gains(**{name: value})
    part = design.uncertainty if sec == "uncertainty" else getattr(design, sec)
    if part is None:
        part = Uncertainty()
    return replace(design, **{sec: replace(part, **{name: value})})
