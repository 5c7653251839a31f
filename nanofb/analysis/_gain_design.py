"""Gain design: meet every condition of ``nanofb check`` with the largest margin, or optimize.

The conditions are those of :func:`nanofb.check.check_design`. The margin of a
condition is ``log10(need / lhs)`` with ``need = rhs`` for ``"<"`` and
``rhs / margin`` for ``"<<"`` (positive: holds, and by how many decades).

Search: a grid over the design variables (geometric where the lower bound is
positive), then Nelder-Mead from the best grid point, both on a fast surrogate:
``check_design`` of the nominal design (milliseconds) plus, with uncertainty,
the exact robust Hurwitz minima of :func:`robust_hurwitz_min` in place of the
grid-searched ``*_exact`` conditions, and the paper's bounds. The final design
is checked with the full ``check_design``; if that disagrees, the best grid
candidates are checked in turn.

A condition is *adjustable* when its margin changes over the search box;
failing conditions that are not (e.g. ``weak_noise_velocity``, fixed by the
plant) are reported with what their left side would need.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._params import Design, DesignError
from ._robust import _validity_limit, resolve_phase, robust_hurwitz_min

__all__ = ["OBJECTIVES", "ConditionMargin", "GainDesignResult", "design_gains", "condition_margin"]

_VARIABLES = ("k_x", "k_I", "T", "gamma_ft")


def condition_margin(lhs: float, rhs: float, relation: str, margin: float) -> float:
    """``log10(need/lhs)``: decades by which a condition holds (negative: fails)."""
    if not (math.isfinite(lhs) or lhs == -math.inf) or math.isnan(rhs):
        return -math.inf
    need = rhs / margin if relation == "<<" else rhs
    if need > 0:
        return math.inf if lhs <= 0 else math.log10(need / lhs)
    return math.inf if lhs < need and relation == "<" else -math.inf


@dataclass(frozen=True)
class ConditionMargin:
    """One condition at the designed gains.

    Attributes
    ----------
    name : str
    passed : bool
        From the full ``check_design``.
    margin : float
        ``log10(need/lhs)``.
    adjustable : bool
        The design variables change it.
    need : str
        For a failed condition: what its left side would need (else ``""``).
    """

    name: str
    passed: bool
    margin: float
    adjustable: bool
    need: str = ""


@dataclass(frozen=True)
class GainDesignResult:
    """Result of :func:`design_gains`.

    Attributes
    ----------
    design : Design
        The design with the chosen gains.
    initial : Design
    objective : str
    objective_value : float
        In the objective's natural unit (see :data:`OBJECTIVES`).
    variables : tuple of str
    bounds : dict
    check : CheckResult
        Full ``check_design`` at the chosen gains.
    margins : tuple of ConditionMargin
    evaluations : int
        Surrogate evaluations.
    """

    design: Design
    initial: Design
    objective: str
    objective_value: float
    variables: tuple[str, ...]
    bounds: dict
    check: Any = field(repr=False)
    margins: tuple[ConditionMargin, ...] = ()
    evaluations: int = 0

    @property
    def unmet(self) -> tuple[ConditionMargin, ...]:
        """Adjustable conditions that still fail (conflicting, or out of bounds)."""
        return tuple(m for m in self.margins if m.adjustable and not m.passed)

    @property
    def fixed_by_plant(self) -> tuple[ConditionMargin, ...]:
        """Failing conditions the design variables cannot change."""
        return tuple(m for m in self.margins if not m.adjustable and not m.passed)

    @property
    def success(self) -> bool:
        """Every adjustable condition passes."""
        return not self.unmet

    @property
    def gains(self) -> dict[str, float]:
        """The chosen values of the design variables."""
        c = self.design.controller
        return {k: float(getattr(c, k)) for k in self.variables}

    @property
    def message(self) -> str:
        """One line: success, or which conditions remain."""
        if self.success:
            text = "every adjustable condition passes"
        else:
            text = "adjustable conditions that still fail: " + ", ".join(m.name for m in self.unmet)
        if self.fixed_by_plant:
            text += "; fixed by the plant, failing: " + ", ".join(m.name for m in self.fixed_by_plant)
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "design": self.design.name, "objective": self.objective, "objective_value": num(self.objective_value),
            "gains": self.gains, "success": self.success, "message": self.message,
            "conditions": [{"name": m.name, "passed": m.passed, "margin_decades": num(m.margin),
                            "adjustable": m.adjustable, "need": m.need} for m in self.margins],
        }

    def plot(self, ax: Any = None) -> Any:
        """Bar chart of the condition margins; returns a plot handle."""
        from ..plot import plot_gain_design

        return plot_gain_design(self, ax=ax)


# --------------------------------------------------------------------- surrogate
class _Surrogate:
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


def _exact_robust(values: Mapping[str, Any], half: Mapping[str, float], phase: str) -> tuple[np.ndarray, np.ndarray]:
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
    ok = np.all(low0[..., 1, :] > 0, axis=-1) & np.all(low0[..., 0, :] > 0, axis=-1) & np.all(slope < 0, axis=-1)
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


def _default_bounds(design: Design, variables: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    c, p = design.controller, design.plant
    kI_hi = p.F_f1 * (p.k_c + 1e4 * p.k_c) / (p.m * design.motion.v_star)
    default = {"k_x": (0.0, max(1e4 * p.k_c, 10 * c.k_x)), "k_I": (1e-3, kI_hi),
               "T": (1e-6, 100.0), "gamma_ft": (1e-4, 1e4)}
    return {k: default[k] for k in variables}


def _need(c: Any, margin: float) -> str:
    limit = c.rhs / margin if c.relation == "<<" else c.rhs
    return f"{c.name}: left side {c.lhs:.3g} {c.unit} must be {'<=' if c.relation == '<<' else '<'} {limit:.3g} {c.unit}"


def _axis(lo: float, hi: float, n: int) -> np.ndarray:
    return np.geomspace(lo, hi, n) if lo > 0 else np.linspace(lo, hi, n)


def _validate(design: Design, objective: str, variables: Any, bounds: Mapping | None) -> tuple:
    if not isinstance(design, Design):
        raise TypeError(f"design_gains expects a Design, got {type(design).__name__}")
    if objective not in OBJECTIVES:
        raise DesignError("objective", f"unknown objective {objective!r}; known: {', '.join(OBJECTIVES)}")
    variables = tuple(variables)
    bad = [v for v in variables if v not in _VARIABLES]
    if bad or not variables or len(set(variables)) != len(variables):
        raise DesignError("variables", f"choose distinct names from {', '.join(_VARIABLES)}, got {variables}")
    b = _default_bounds(design, variables)
    for k, lohi in (bounds or {}).items():
        if k not in variables:
            raise DesignError(f"bounds.{k}", f"not a design variable (variables: {', '.join(variables)})")
        lo, hi = (float(x) for x in lohi)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi) or (k == "T" and lo <= 0):
            raise DesignError(f"bounds.{k}", f"need finite 0 <= min < max{' and min > 0' if k == 'T' else ''}, "
                                             f"got ({lo:g}, {hi:g})")
        b[k] = (lo, hi)
    return variables, b


def design_gains(
    design: Design, *, objective: str = "margin", bounds: Mapping[str, tuple[float, float]] | None = None,
    variables: tuple[str, ...] = ("k_x", "k_I"), margin: float = 10.0, travel: float | None = None,
    phase: str = "auto", n_grid: int | None = None, refine: bool = True, progress: bool | None = None,
) -> GainDesignResult:
    """Choose gains that meet every ``nanofb check`` condition, with the largest margin or an objective.

    Parameters
    ----------
    design : Design
        Plant, motion, uncertainty and the starting controller.
    objective : {"margin", "variance", "settling", "robust"}, optional
        ``"margin"``: maximize the smallest margin (decades) of the adjustable
        conditions. The others minimize, subject to every adjustable condition
        passing: the stationary position variance (exact, with ``k_I``), the
        slowest-pole settling time ``4/|Re p|``, or (``"robust"``) maximize the
        factor by which the uncertainty box may grow.
    bounds : mapping, optional
        ``{name: (min, max)}`` per variable (internal units = SI for gains).
    variables : tuple of str, optional
        Which of ``k_x, k_I, T, gamma_ft`` to choose (default ``k_x, k_I``).
    margin : float, optional
        The ``"<<"`` factor of ``check_design``.
    travel : float, optional
        Travel [nm] for ``check_design`` (default: its own).
    phase : {"auto", "locked", "independent"}, optional
        Phase model of the robust surrogate.
    n_grid : int, optional
        Grid points per variable (default 21 for two variables).
    refine : bool, optional
        Nelder-Mead refinement after the grid.
    progress : bool, optional

    Returns
    -------
    GainDesignResult
    """
    from scipy.optimize import minimize

    from ..check import check_design
    from ._progress import progress_bar

    variables, b = _validate(design, objective, variables, bounds)
    n_grid = n_grid or {1: 41, 2: 21, 3: 9}.get(len(variables), 6)
    axes = [_axis(*b[k], n_grid) for k in variables]
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = [dict(zip(variables, (float(m.flat[i]) for m in mesh), strict=True)) for i in range(mesh[0].size)]
    sur = _Surrogate(design, margin, travel, phase)
    rows = []
    with progress_bar(total=len(pts), desc="design grid", enabled=progress) as bar:
        for start in range(0, len(pts), 64):
            names, M = sur(pts[start : start + 64])
            rows.append(M)
            bar.update(len(M))
    M = np.concatenate(rows)
    finite = np.where(np.isfinite(M), M, np.sign(M) * 1e6)
    adjustable = np.ptp(finite, axis=0) > 1e-12
    fn, natural, _ = OBJECTIVES[objective]

    def score(points: list[dict], margins: np.ndarray) -> np.ndarray:
        worst = np.min(np.where(adjustable[None, :], margins, np.inf), axis=1)
        val = fn(design, points, margins, adjustable)
        if objective == "margin":
            return val
        return np.where(worst >= 0, val, 1e3 - np.maximum(worst, -1e3))

    s = score(pts, M)
    order = np.argsort(s, kind="stable")
    best = pts[int(order[0])]
    if refine:
        lo = np.array([b[k][0] for k in variables])
        hi = np.array([b[k][1] for k in variables])
        logv = lo > 0
        tr = lambda p: np.where(logv, np.log10(np.where(logv, p, 1.0)), p)  # noqa: E731
        a, z = tr(lo), tr(hi)

        def unpack(u: np.ndarray) -> dict:
            v = a + np.clip(u, 0.0, 1.0) * (z - a)
            v[logv] = 10.0 ** v[logv]
            return dict(zip(variables, (float(x) for x in v), strict=True))

        def f(u: np.ndarray) -> float:
            p = unpack(u)
            return float(score([p], sur([p])[1])[0])

        u0 = (tr(np.array([best[k] for k in variables])) - a) / (z - a)
        res = minimize(f, u0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-9, "maxfev": 300})
        cand = unpack(res.x)
        if f(res.x) <= s[order[0]]:
            best = cand
    candidates = [best] + [pts[int(i)] for i in order[:8]]
    chosen, check = None, None
    for p in candidates:
        check = check_design(design.with_gains(**p), margin=margin, travel=travel)
        chosen = chosen or (p, check)
        if all(c.passed for c in check.conditions if _adjustable(c, names, adjustable)):
            chosen = (p, check)
            break
    p, check = chosen
    final = design.with_gains(**p)
    final = type(final)(final.plant, final.motion, final.controller, final.uncertainty, final.initial,
                        name=f"{design.name}-designed")
    margins = tuple(
        ConditionMargin(c.name, bool(c.passed), condition_margin(c.lhs, c.rhs, c.relation, margin),
                        _adjustable(c, names, adjustable), "" if c.passed else _need(c, margin))
        for c in check.conditions)
    value = float(natural(fn(design, [p], sur([p])[1], adjustable)[0]))
    return GainDesignResult(final, design, objective, value, variables, b, check, margins, sur.evaluations)


def _adjustable(c: Any, names: list[str], adjustable: np.ndarray) -> bool:
    if c.name in names:
        return bool(adjustable[names.index(c.name)])
    return bool(c.gain_dependent)
