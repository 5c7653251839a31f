"""Exact worst case of an uncertain-system expression over the uncertainty box.

The set searched (documented in ``docs/conditions.md#exact-robust-conditions``):

* every uncertainty ``D`` the expression depends on ranges over ``[-|D|, |D|]``
  (``|D|`` from the design);
* the controller phase ``theta`` over a full period (the tip's starting
  position in the lattice is arbitrary);
* the plant phase ``theta_p = theta + psi`` where ``psi`` is the phase drift
  ``Dphi + 2 pi x* (1/(a + Da) - 1/a)`` reached for ``x*`` in ``[0, travel]``.

Treating ``theta`` and ``psi`` as independent is conservative by at most the
drift accumulated over one lattice period, ``2 pi |Da|/(a - |Da|)``.

The minimum is found on a grid (vertices and centre of the box for the other
uncertainties, a 9-point grid in ``Da``, 72 x 48 points in ``theta`` x ``psi``)
and then polished by bounded L-BFGS-B from the best grid points.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..symbolic import numeric_function
from ..symbolic._symbols import UNCERTAINTY_KEYS

__all__ = ["WorstCase", "worst_case", "drift_range"]

_N_THETA = 72
_N_PSI = 48
_N_DA = 9


@dataclass(frozen=True)
class WorstCase:
    """Minimum of an expression over the uncertainty set.

    Attributes
    ----------
    value : float
        The minimum found.
    point : dict
        Where: uncertainties, ``theta``, ``theta_p`` and ``psi``.
    evaluations : int
        Number of function evaluations used.
    """

    value: float
    point: dict
    evaluations: int


def drift_range(values: Mapping[str, float], Da: float, travel: float) -> tuple[float, float]:
    """Range of ``psi = theta_p - theta`` over ``x*`` in ``[0, travel]`` and ``|Dphi'| <= |Dphi|``."""
    a = values["a"]
    drift = 2.0 * math.pi * travel * (1.0 / (a + Da) - 1.0 / a)
    dphi = abs(values.get("Dphi", 0.0))
    return -dphi + min(0.0, drift), dphi + max(0.0, drift)


def worst_case(expr: sp.Expr, values: Mapping[str, float], *, travel: float) -> WorstCase:
    """Minimize ``expr`` (uncertain-system symbols) over the uncertainty set.

    Parameters
    ----------
    expr : sympy.Expr
        Expression in the parameters, the uncertainties, ``theta``, ``theta_p``.
    values : mapping
        Design values (:meth:`nanofb.Design.values`); ``|D|`` are the box half-widths.
    travel : float
        Travel [nm] over which the phase drift accumulates.

    Returns
    -------
    WorstCase
    """
    from scipy.optimize import minimize

    fn = numeric_function(expr)
    free = set(fn.arg_names)
    box_keys = [k for k in UNCERTAINTY_KEYS if k in free and k not in ("Da", "Dphi")]
    half = {k: abs(float(values.get(k, 0.0))) for k in UNCERTAINTY_KEYS}

    # ---------------------------------------------------------------- grid
    theta = np.linspace(0.0, 2.0 * math.pi, _N_THETA, endpoint=False)
    da_grid = np.linspace(-half["Da"], half["Da"], _N_DA) if half["Da"] > 0 else np.zeros(1)
    levels = [np.array([-1.0, 0.0, 1.0]) * half[k] if half[k] > 0 else np.zeros(1) for k in box_keys]
    best: list[tuple[float, dict]] = []
    n_eval = 0
    for da in da_grid:
        lo, hi = drift_range(values, float(da), travel)
        if hi - lo >= 2.0 * math.pi:
            lo, hi = 0.0, 2.0 * math.pi
        psi = np.linspace(lo, hi, _N_PSI) if hi > lo else np.array([lo])
        TH, PS = np.meshgrid(theta, psi, indexing="ij")
        for combo in itertools.product(*levels):
            point = {**values, **dict(zip(box_keys, combo, strict=True)), "Da": float(da)}
            point["theta"], point["theta_p"] = TH, TH + PS
            f = np.broadcast_to(fn(point), TH.shape)
            n_eval += f.size
            i = np.unravel_index(int(np.argmin(f)), f.shape)
            where = {k: float(point[k]) for k in box_keys}
            where.update(Da=float(da), theta=float(TH[i]), psi=float(PS[i]), lo=lo, hi=hi)
            best.append((float(f[i]), where))
    best.sort(key=lambda b: b[0])

    # -------------------------------------------------------------- polish
    names = [*box_keys, "Da", "theta", "psi"]

    def unpack(x: np.ndarray) -> dict:
        p = {**values, **dict(zip(names, (float(v) for v in x), strict=True))}
        p["theta_p"] = p["theta"] + p["psi"]
        return p

    def objective(x: np.ndarray) -> float:
        return float(fn(unpack(x)))

    candidates = [best[0]]
    for _, where in best[:3]:
        x0 = np.array([where[n] for n in names])
        lo, hi = drift_range(values, where["Da"], travel)
        if hi - lo >= 2.0 * math.pi:
            lo, hi = -math.inf, math.inf
        bounds = [(-half[k], half[k]) for k in box_keys]
        bounds += [(-half["Da"], half["Da"]), (None, None), (_fin(lo), _fin(hi))]
        res = minimize(objective, x0, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
        n_eval += int(res.nfev)
        x = res.x
        # the psi range depends on Da; a polished point must stay inside its own range
        lo2, hi2 = drift_range(values, float(x[len(box_keys)]), travel)
        inside = (hi2 - lo2 >= 2.0 * math.pi) or (lo2 - 1e-12 <= x[-1] <= hi2 + 1e-12)
        if inside:
            candidates.append((float(res.fun), dict(zip(names, (float(v) for v in x), strict=True))))
    result_value, result_point = min(candidates, key=lambda c: c[0])
    point = {k: v for k, v in result_point.items() if k in names}
    point["theta"] = float(np.mod(point["theta"], 2 * math.pi))
    point["theta_p"] = point["theta"] + point["psi"]
    return WorstCase(result_value, point, n_eval)


def _fin(x: float) -> float | None:
    return None if not math.isfinite(x) else x
