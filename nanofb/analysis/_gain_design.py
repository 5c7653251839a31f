"""Gain design: meet every condition of ``nanofb check`` with the largest margin, or optimize.

The conditions are those of :func:`nanofb.check.check_design`. The margin of a
condition is ``log10(need / lhs)`` with ``need = rhs`` for ``"<"`` and
``rhs / margin`` for ``"<<"`` (positive: holds, and by how many decades).

Search: a grid over the design variables (geometric where the lower bound is
positive), then Nelder-Mead from the best grid point, both on a fast surrogate:
the continuous conditions of ``check_design`` on the nominal design
(milliseconds; ``sampled=False``) plus, with uncertainty, the exact robust
Hurwitz minima of :func:`robust_hurwitz_min` in place of the grid-searched
``*_exact`` conditions, and the paper's bounds. The final design is checked
with the full ``check_design``, the gate of ``nanofb check``, sampled loop
included (``sampled_loop_stable``, ``settled_loop_map_stable``: adjustable, since
the gains change them); if that disagrees, the best grid candidates are checked
in turn, and when none passes the result is not a success and names what fails
(``nanofb design`` exits 1), so a design that ``nanofb check`` fails is never
presented as met.

A condition is *adjustable* when its margin changes over the search box;
failing conditions that are not (e.g. ``weak_noise_velocity``, fixed by the
plant) are reported with what their left side would need.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._config import progress_bar
from .._inputs import parse_margin, parse_travel
from .._params import Design, DesignError
from ..check import CheckResult, Condition, check_design, margin_decades
from ..html import result_html
from ..plot import plot_gain_design
from ._design_objectives import _VARIABLES, OBJECTIVES, Surrogate

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["ConditionMargin", "GainDesignResult", "design_gains"]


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
    gain_dependent : bool
        Some controller parameter changes it (possibly one not varied).
    need : str
        For a failed condition: what its left side would need (else ``""``).
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    name: str
    passed: bool
    margin: float
    adjustable: bool
    gain_dependent: bool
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

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design: Design
    initial: Design
    objective: str
    objective_value: float
    variables: tuple[str, ...]
    bounds: dict
    check: CheckResult = field(repr=False)
    margins: tuple[ConditionMargin, ...] = ()
    evaluations: int = 0

    @property
    def unmet(self) -> tuple[ConditionMargin, ...]:
        """Adjustable conditions that still fail (conflicting, or out of bounds)."""
        return tuple(m for m in self.margins if m.adjustable and not m.passed)

    @property
    def fixed_by_plant(self) -> tuple[ConditionMargin, ...]:
        """Failing conditions no controller parameter changes (plant, motion or travel)."""
        return tuple(m for m in self.margins if not m.gain_dependent and not m.passed)

    @property
    def not_varied(self) -> tuple[ConditionMargin, ...]:
        """Failing conditions that depend only on controller parameters not among the variables."""
        return tuple(m for m in self.margins if m.gain_dependent and not m.adjustable and not m.passed)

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
        if self.not_varied:
            text += ("; failing, changed only by controller parameters not varied (try variables "
                     "k_x, k_I, T, gamma_ft): " + ", ".join(m.name for m in self.not_varied))
        if self.fixed_by_plant:
            text += "; fixed by the plant, failing: " + ", ".join(m.name for m in self.fixed_by_plant)
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "design": self.design.name, "objective": self.objective,
            "objective_value": num(self.objective_value),
            "gains": self.gains, "success": self.success, "message": self.message,
            "conditions": [{"name": m.name, "passed": m.passed, "margin_decades": num(m.margin),
                            "adjustable": m.adjustable, "gain_dependent": m.gain_dependent, "need": m.need}
                           for m in self.margins],
        }

    def plot(self, ax: Axes | None = None) -> Any:
        """Bar chart of the condition margins; returns a plot handle."""
        return plot_gain_design(self, ax=ax)


def _default_bounds(design: Design, variables: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    c, p = design.controller, design.plant
    kI_hi = p.F_f1 * (p.k_c + 1e4 * p.k_c) / (p.m * design.motion.v_star)
    default = {"k_x": (0.0, max(1e4 * p.k_c, 10 * c.k_x)), "k_I": (1e-3, kI_hi),
               "T": (1e-6, 100.0), "gamma_ft": (1e-4, 1e4)}
    return {k: default[k] for k in variables}


def _need(c: Condition, margin: float) -> str:
    lhs, rhs, unit = c.shown  # the design file's units: this is a message for people
    limit = rhs / margin if c.relation == "<<" else rhs
    rel = "<=" if c.relation == "<<" else "<"
    unit = "" if unit == "1" else f" {unit}"  # a ratio (a spectral radius): no unit to name
    return f"{c.name}: left side {lhs:.3g}{unit} must be {rel} {limit:.3g}{unit}"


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
            extra = " and min > 0" if k == "T" else ""
            raise DesignError(f"bounds.{k}", f"need finite 0 <= min < max{extra}, got ({lo:g}, {hi:g})")
        b[k] = (lo, hi)
    return variables, b


def _refine(best: dict, best_score: float, score: Callable[[list[dict], np.ndarray], np.ndarray],
            sur: Surrogate, b: dict[str, tuple[float, float]], variables: tuple[str, ...]) -> dict:
    """Nelder-Mead from the grid's ``best`` in the unit box (log axes where the bounds are positive).

    Returns the refined point where it scores no worse than ``best_score``, else ``best``.
    """
    # scipy.optimize takes ~0.3 s to import: kept out of `nanofb --help` (the cli imports analysis)
    from scipy.optimize import minimize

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
    return cand if f(res.x) <= best_score else best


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
    variables, b = _validate(design, objective, variables, bounds)
    margin, travel = parse_margin(margin), parse_travel(travel)
    n_grid = n_grid or {1: 41, 2: 21, 3: 9}.get(len(variables), 6)
    axes = [_axis(*b[k], n_grid) for k in variables]
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = [dict(zip(variables, (float(m.flat[i]) for m in mesh), strict=True)) for i in range(mesh[0].size)]
    sur = Surrogate(design, margin, travel, phase)
    rows = []
    with progress_bar(total=len(pts), desc="design grid", enabled=progress) as bar:
        for start in range(0, len(pts), 64):
            names, M = sur(pts[start : start + 64])
            rows.append(M)
            bar.update(len(M))
    M = np.concatenate(rows)
    finite = np.where(np.isfinite(M), M, np.sign(M) * 1e6)
    adjustable = np.ptp(finite, axis=0) > 1e-12
    chosen_objective = OBJECTIVES[objective]
    fn, natural = chosen_objective.score, chosen_objective.report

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
        best = _refine(best, float(s[order[0]]), score, sur, b, variables)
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
        ConditionMargin(c.name, bool(c.passed), margin_decades(c.lhs, c.rhs, c.relation, margin),
                        _adjustable(c, names, adjustable), bool(c.gain_dependent),
                        "" if c.passed else _need(c, margin))
        for c in check.conditions)
    value = float(natural(fn(design, [p], sur([p])[1], adjustable)[0]))
    return GainDesignResult(final, design, objective, value, variables, b, check, margins, sur.evaluations)


def _adjustable(c: Condition, names: list[str], adjustable: np.ndarray) -> bool:
    if c.name in names:
        return bool(adjustable[names.index(c.name)])
    return bool(c.gain_dependent)
