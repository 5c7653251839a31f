"""Plausible ranges of the design parameters, checked when a design is loaded (README, "Design files")."""

from __future__ import annotations

import math
from dataclasses import fields

from ._params import UNITS, Design, DesignError

__all__ = ["RANGES", "check_ranges"]


#: Plausible magnitude of every parameter, ``(low, high)`` in its internal unit (:data:`UNITS`),
#: checked when a design file is loaded (:func:`check_ranges`). A signed parameter (``F_f0``,
#: ``x0``, ``dxhat0``, ``Dphi``) is bounded in magnitude; the uncertainty offsets are bounded
#: through the true plant ``nominal + D``, which must lie in the same ranges. The ranges are
#: decades wider than any AFM (cantilevers 0.01-100 N/m, tips 1e-12-1e-9 kg, lattices
#: 0.1-1 nm, scan speeds nm/s to mm/s) and keep the simulator's arithmetic in double
#: precision: ``k_c/m``, ``F/m`` and ``m v*/F_f1`` stay far inside 1e+-300, and a sample period
#: of 1 ns or more is one that a digital controller can have. The README table lists them.
RANGES: dict[str, tuple[float, float]] = {
    "k_c": (1e-6, 1e6),
    "m": (1e-20, 1e-3),
    "F_f0": (0.0, 1e6),
    "F_f1": (1e-6, 1e6),
    "F_f2": (0.0, 1e6),
    "v_1": (1e-9, 1e9),
    "a": (1e-3, 1e3),
    "D_xi": (0.0, 1e6),
    "D_eta": (0.0, 1e6),
    "v_star": (1e-6, 1e9),
    "k_x": (0.0, 1e9),
    "k_I": (0.0, 1e20),
    "T": (1e-9, 1e6),
    "Ts": (1e-9, 1e6),
    "gamma_ft": (0.0, 1e9),
    "Dphi": (0.0, 2 * math.pi),
    "x0": (0.0, 1e9),
    "v0": (1e-6, 1e9),
    "dxhat0": (0.0, 1e9),
    "lowpass_tau": (1e-9, 1e6),
    "kalman_disturbance": (1e-30, 1e30),
    "Ts_min": (1e-9, 1e6),
    "sigma_x_max": (1e-9, 1e9),
    "mean_error_max": (1e-9, 1e9),
    "stick_slip_threshold": (1.0, 1e6),
}
for _name in ("k_x", "k_I", "T", "gamma_ft"):  # the spec's bounds lie in the parameter's own range
    RANGES[f"{_name}_min"] = RANGES[f"{_name}_max"] = RANGES[_name]


#: Parameters whose sign is free: :data:`RANGES` bounds their magnitude.
_SIGNED = frozenset({"F_f0", "x0", "dxhat0", "Dphi", "kalman_design_phase"})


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
        for name in ("k_c", "F_f0", "F_f1", "F_f2", "v_1", "a"):
            value = getattr(true, name)
            if not _in_range(name, value):
                raise DesignError(f"uncertainty.D{name}", f"makes the true {name} = {value:g} {UNITS[name]}, "
                                  f"outside the plausible range {_range_text(name)}")
