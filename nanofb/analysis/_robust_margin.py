"""Exact frozen-time robust stability margin of a design over its uncertainty box.

The exact minimum over the box and the lattice phases is
:func:`nanofb.symbolic.robust_hurwitz_min` (its notes say why a finite set of
scenarios is exact); this module turns it into a design's margin: stable or
not, the largest robust ``k_I``, the worst stiffness loss, and the largest
factor on the box that keeps robust stability. See ``docs/analysis.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._params import Design
from ..html import result_html
from ..symbolic import (
    box_half_widths,
    box_validity_limit,
    hurwitz_box_keys,
    resolve_phase,
    robust_bounds,
    robust_hurwitz_min,
    stiffness_min,
)

__all__ = ["RobustMargin", "robust_margin", "uncertainty_scale_margin"]


@dataclass(frozen=True)
class RobustMargin:
    """Exact frozen-time robust stability of one design.

    Attributes
    ----------
    stable : bool
        Stable for every parameter in the box and every phase of the model.
    hurwitz_min : tuple of float
        Minima of ``(a2, a1 - a0/a2, a0)`` [1/s, 1/s**2, 1/s**3].
    kI_max : float
        Largest robustly stable ``k_I`` at this ``k_x`` [nN/(nm s)] (``nan`` if none).
    delta_x : float
        Exact worst-case loss of ``m a1`` below ``k_c + k_x`` [nN/nm].
    scale_margin : float
        Largest factor on every ``|D|`` that keeps robust stability (``inf``: unbounded).
    witness : dict
        Worst scenario (uncertainty values, ``theta``, ``theta_p``).
    phase : str
    exact : bool
        Always ``True`` (the method is exact; see module notes).
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    stable: bool
    hurwitz_min: tuple[float, float, float]
    kI_max: float
    delta_x: float
    scale_margin: float
    witness: dict = field(repr=False)
    phase: str = "locked"
    exact: bool = True


def robust_margin(design: Design, *, phase: str = "auto", scale: bool = True) -> RobustMargin:
    """Exact frozen-time robust stability margin of ``design``.

    Parameters
    ----------
    design : Design
        With an uncertainty section (without one the nominal system is analysed).
    phase : {"auto", "locked", "independent"}, optional
        Phase model; ``"auto"`` is ``"independent"`` when ``Da != 0``.
    scale : bool, optional
        Also compute :attr:`RobustMargin.scale_margin` (bisection).

    Returns
    -------
    RobustMargin

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import robust_margin
    >>> robust_margin(PRESETS["paper-uncertain"]).stable
    False
    """
    phase = resolve_phase(design, phase)
    values = design.values()
    half = box_half_widths(design)
    hmin, witness = robust_hurwitz_min(values, half, phase=phase, with_witness=True)
    stable = bool(np.all(hmin > 0) and values["gamma_ft"] > 0)
    kI_max = float(robust_bounds(values, half, phase=phase).kI_max)
    delta_x = values["k_c"] + values["k_x"] - stiffness_min(values, half, phase)
    rho = uncertainty_scale_margin(design, phase=phase) if scale else math.nan
    return RobustMargin(stable, tuple(float(x) for x in hmin), kI_max, float(delta_x), rho,
                        witness or {}, phase)


def uncertainty_scale_margin(design: Design, *, phase: str = "auto", rtol: float = 1e-9) -> float:
    """Largest ``rho`` such that the box ``rho |D|`` is robustly stable (bisection, exact test).

    Returns ``0`` if the nominal design is unstable and ``inf`` if no uncertainty
    that enters the state matrix is present. When robust stability holds up to
    the factor at which a true parameter (``k_c, F_f1, a``) would reach zero,
    that factor is returned.
    """
    if design.uncertainty is None:
        return math.inf
    phase = resolve_phase(design, phase)
    values = design.values()
    gamma_ok = values["gamma_ft"] > 0

    def ok(rho: float) -> bool:
        h, _ = robust_hurwitz_min(values, box_half_widths(design, rho), phase=phase)
        return bool(gamma_ok and np.all(h > 0))

    if not ok(0.0):
        return 0.0
    if not hurwitz_box_keys(box_half_widths(design)) and design.uncertainty.Dphi == 0:
        return math.inf
    hi_cap = box_validity_limit(design)
    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, 2.0 * hi
        if hi >= hi_cap or hi > 1e12:
            hi = min(hi, hi_cap)
            if ok(hi * (1 - 1e-12)):
                return hi
            break
    while hi - lo > rtol * hi and hi > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo if hi > 1e-12 else 0.0
