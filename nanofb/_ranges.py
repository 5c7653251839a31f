"""Plausible ranges of the design parameters, checked when a design is loaded (README, "Design files")."""

from __future__ import annotations

from dataclasses import fields

from . import _schema
from ._params import UNITS, Design, DesignError

__all__ = ["RANGES", "check_ranges"]


#: Plausible magnitude of every parameter, ``(low, high)`` in its internal unit (:data:`UNITS`),
#: checked when a design file is loaded (:func:`check_ranges`): a view of :mod:`nanofb._schema`,
#: where each key's range is written. A signed parameter (``F_f0``, ``x0``, ``dxhat0``, ``Dphi``)
#: is bounded in magnitude; the uncertainty offsets are bounded through the true plant
#: ``nominal + D``, which must lie in the same ranges. The ranges are decades wider than any AFM
#: (cantilevers 0.01-100 N/m, tips 1e-12-1e-9 kg, lattices 0.1-1 nm, scan speeds nm/s to mm/s)
#: and keep the simulator's arithmetic in double precision: ``k_c/m``, ``F/m`` and ``m v*/F_f1``
#: stay far inside 1e+-300, and a sample period of 1 ns or more is one that a digital controller
#: can have. The README table lists them. The spec's gain bounds lie in the gain's own range.
RANGES: dict[str, tuple[float, float]] = _schema.RANGES

#: Parameters whose sign is free: :data:`RANGES` bounds their magnitude.
_SIGNED = _schema.SIGNED


def _in_range(name: str, value: float) -> bool:
    lo, hi = RANGES[name]
    v = abs(value) if name in _SIGNED else value
    return v == 0.0 == lo or lo <= v <= hi


def _range_text(name: str) -> str:
    lo, hi = RANGES[name]
    what = f"|{name}|" if name in _SIGNED else name
    return f"{what} in [{lo:g}, {hi:g}] {UNITS[name]}"


def check_ranges(design: Design) -> None:
    """Refuse a design whose parameters lie outside :data:`RANGES` (one-line :class:`DesignError`).

    Checks the nominal values, the true plant ``nominal + uncertainty`` and the
    initial state; the design-file loader calls it.
    """
    groups = (("plant", design.plant), ("motion", design.motion), ("controller", design.controller),
              ("initial", design.initial), ("uncertainty", design.uncertainty), ("spec", design.spec))
    for section, obj in groups:
        if obj is None:
            continue
        for f in fields(obj):
            value = getattr(obj, f.name)
            if value is not None and f.name in RANGES and not _in_range(f.name, value):
                raise DesignError(f"{section}.{f.name}", f"{value:g} {UNITS[f.name]} is outside the "
                                  f"plausible range {_range_text(f.name)} (README, Design files)")
    if design.uncertainty is not None:
        true = design.true_plant()
        for name in _schema.PERTURBED_KEYS:
            value = getattr(true, name)
            if not _in_range(name, value):
                raise DesignError(f"uncertainty.D{name}", f"makes the true {name} = {value:g} {UNITS[name]}, "
                                  f"outside the plausible range {_range_text(name)}")
