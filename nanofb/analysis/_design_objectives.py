"""Surrogate condition margins and the objectives of :func:`nanofb.analysis.design_gains`."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .._params import Design, DesignError
from ._robust import _validity_limit, resolve_phase, robust_hurwitz_min

__all__ = ["OBJECTIVES", "VARIABLES", "Surrogate", "condition_margin"]

#: Controller parameters a design may choose.
VARIABLES = ("k_x", "k_I", "T", "gamma_ft")
_VARIABLES = VARIABLES


def condition_margin(lhs: float, rhs: float, relation: str, margin: float) -> float:
    """``log10(need/lhs)``: decades by which a condition holds (negative: fails)."""
    if not (math.isfinite(lhs) or lhs == -math.inf) or math.isnan(rhs):
        return -math.inf
    need = rhs / margin if relation == "<<" else rhs
    if need > 0:
        return math.inf if lhs <= 0 else math.log10(need / lhs)
    return math.inf if lhs < need and relation == "<" else -math.inf


# --------------------------------------------------------------------- surrogate
class Surrogate:
    """Margins of all conditions for a batch of gain points, fast."""

    def __init__(self, design: Design, margin: float, travel: float | None, phase: str):
        self.design, self.margin, self.travel = design, margin, travel
        self.phase = resolve_phase(design, phase)
        self.evaluations = 0

    def __call__(self, points: list[dict[str, float]]) -> tuple[list[str], np.ndarray]:
        from ..check import check_design

        names: list[str] = []
        rows = []
        for p in points:
            d = self.design.with_gains(**p)
            # extreme corners of the box (e.g. gamma_ft T >> 1) overflow some sides: those fail (-inf)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                res = check_design(d.nominal(), margin=self.margin, travel=self.travel)
            names = list(res.names())
            rows.append([condition_margin(c.lhs, c.rhs, c.relation, self.margin) for c in res.conditions])
        self.evaluations += len(points)
        out = np.array(rows, dtype=float)
        if self.design.uncertainty is not None:
            extra_names, extra = self._uncertain(points)
            names += extra_names
            out = np.concatenate([out, extra], axis=1)
        return names, out

    def _uncertain(self, points: list[dict[str, float]]) -> tuple[list[str], np.ndarray]:
        from ..symbolic import first_order_stiffness, numeric_function, paper_bounds

        values = self.design.values()
        batch = {k: np.array([p.get(k, values[k]) for p in points]) for k in _VARIABLES}
        half = {k: abs(v) for k, v in values.items() if k.startswith("D")}
        pb = paper_bounds()
        f = numeric_function([pb["delta_x"], first_order_stiffness()[0], pb["kI_max"]])
        dx, stiff, kmax = np.moveaxis(np.broadcast_to(f({**values, **batch}), (len(points), 3)), -1, 0)
        a1min, kI_exact = _exact_robust({**values, **batch}, half, self.phase)
        loss = stiff - float(values["m"]) * a1min
        cols = [
            [condition_margin(a, b, "<", 1.0) for a, b in zip(dx, stiff, strict=True)],
            [condition_margin(a, b, "<", 1.0) for a, b in zip(batch["k_I"], kmax, strict=True)],
            [condition_margin(a, b, "<", 1.0) for a, b in zip(loss, stiff, strict=True)],
            [condition_margin(a, b, "<", 1.0) for a, b in zip(batch["k_I"], kI_exact, strict=True)],
        ]
        names = ["uncertainty_delta_x", "kI_robust", "uncertainty_delta_x_exact", "kI_robust_exact"]
        return names, np.array(cols, dtype=float).T


def _exact_robust(values: Mapping[str, Any], half: Mapping[str, float],
                  phase: str) -> tuple[np.ndarray, np.ndarray]:
    """Per point: exact min of ``a1`` over the box and phases, and the exact robust ``k_I`` bound.

    At ``k_I = 0`` the second Hurwitz condition ``a1 - a0/a2`` is ``a1``; per
    scenario it is affine in ``k_I`` (see :mod:`._robust`).
    """
    low0, _ = robust_hurwitz_min({**values, "k_I": 0.0 * np.asarray(values["k_I"])}, half, phase=phase,
                                 reduce=False)
    low1, _ = robust_hurwitz_min({**values, "k_I": np.ones_like(np.asarray(values["k_I"]))}, half,
                                 phase=phase, reduce=False)
    tiny = np.finfo(float).tiny
    k_ref = np.median(-low0[..., 1, :] / np.minimum(low1[..., 1, :] - low0[..., 1, :], -tiny), axis=-1)
    k_ref = np.where(np.isfinite(k_ref) & (k_ref > 0), k_ref, 1.0)
    lowr, _ = robust_hurwitz_min({**values, "k_I": k_ref}, half, phase=phase, reduce=False)
    slope = (lowr[..., 1, :] - low0[..., 1, :]) / k_ref[..., None]
    ok = np.all(low0[..., 1, :] > 0, axis=-1) & np.all(low0[..., 0, :] > 0, axis=-1)
    ok &= np.all(slope < 0, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.min(-low0[..., 1, :] / np.where(slope < 0, slope, -tiny), axis=-1)
    return low0[..., 1, :].min(axis=-1), np.where(ok, roots, np.nan)


# --------------------------------------------------------------------- objectives
def _obj_margin(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    return -np.min(np.where(adj[None, :], margins, np.inf), axis=1)


def _obj_variance(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    from ..symbolic import stationary_covariance

    values = design.values()
    batch = {k: np.array([p.get(k, values[k]) for p in pts]) for k in _VARIABLES}
    P = stationary_covariance("full").numeric({**values, **batch})
    vx = P[..., 0, 0]
    return np.where(vx > 0, np.log10(np.abs(vx)), np.inf)


def _obj_settling(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    from ..symbolic import error_system
    from ._statespace import design_values, graded_scales, scale_matrix

    values = {k: np.array([p.get(k, getattr(design.controller, k)) for p in pts]) for k in _VARIABLES}
    A = error_system(False).A_numeric(design_values(design, theta=0.0, **values))
    re = np.linalg.eigvals(scale_matrix(A, graded_scales(A))).real.max(axis=-1)
    return np.where(re < 0, np.log10(4.0 / np.abs(re)), np.inf)


def _obj_robust(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    if design.uncertainty is None:
        raise DesignError("objective", "'robust' needs a design with an uncertainty section")
    values = design.values()
    batch = {k: np.array([p.get(k, values[k]) for p in pts]) for k in _VARIABLES}
    half = {k: abs(v) for k, v in values.items() if k.startswith("D")}
    phase = resolve_phase(design, "auto")
    cap = min(64.0, _validity_limit(design) * (1 - 1e-9))
    lo, hi = np.zeros(len(pts)), np.full(len(pts), cap)
    for _ in range(40):  # vectorized bisection on the box factor (exact robust test)
        mid = 0.5 * (lo + hi)
        h, _ = robust_hurwitz_min({**values, **batch}, half, phase=phase, factor=mid)
        ok = np.all(h > 0, axis=-1)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return -lo


#: Objective name -> (function(design, points, margins, adjustable) -> values to minimize,
#: conversion of the minimized value to the reported one, its description).
OBJECTIVES: dict[str, tuple[Callable, Callable, str]] = {
    "margin": (_obj_margin, lambda v: -v, "smallest margin of the adjustable conditions [decades]"),
    "variance": (_obj_variance, lambda v: 10.0**v, "stationary position variance V_x [nm**2]"),
    "settling": (_obj_settling, lambda v: 10.0**v, "slowest-pole settling time 4/|Re p| [s]"),
    "robust": (_obj_robust, lambda v: -v, "largest factor on the uncertainty box keeping robust stability"),
}


