"""Surrogate condition margins and the objectives of :func:`nanofb.analysis.design_gains`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .._inputs import GAIN_AXES
from .._params import Design, DesignError
from ..check import N_SAMPLED_PHASES, check_design, margin_decades, sampled_cost_note
from ..estimators import estimator_choice
from ..symbolic import (
    box_half_widths,
    box_validity_limit,
    error_system,
    first_order_stiffness,
    lyapunov_covariance,
    numeric_function,
    paper_bounds,
    resolve_phase,
    robust_bounds,
    robust_hurwitz_min,
)
from ._sampled_region import sampled_radius
from ._statespace import design_values, scaled_eigvals

__all__ = ["OBJECTIVES", "Objective", "register_objective", "Surrogate", "MAX_SCREEN_STATES"]

#: Largest estimator state count for which the surrogate screens ``sampled_loop_stable`` at every
#: point (an eigenproblem of ``n + 5`` states per lattice phase and point): the ``direct``, ``kalman``
#: and ``ideal`` estimators, not the paper window's ``T/Ts`` taps, whose sampled loop the final
#: ``check_design`` of each candidate judges instead.
MAX_SCREEN_STATES = 16

_VARIABLES = tuple(GAIN_AXES)


# --------------------------------------------------------------------- surrogate
class Surrogate:
    """Margins of all conditions for a batch of gain points, fast."""

    def __init__(self, design: Design, margin: float, travel: float | None, phase: str):
        self.design, self.margin, self.travel = design, margin, travel
        self.phase = resolve_phase(design, phase)
        self.evaluations = 0
        c = design.controller
        self.choice = estimator_choice(c.estimator, **c.estimator_params())
        n_est = self.choice.linear_model(design, Ts=c.sample_period, theta=0.0).n_states
        self.screen_sampled = sampled_cost_note(design) is None and n_est <= MAX_SCREEN_STATES

    def __call__(self, points: list[dict[str, float]]) -> tuple[list[str], np.ndarray]:
        names: list[str] = []
        rows = []
        for p in points:
            d = self.design.with_gains(**p)
            # extreme corners of the box (e.g. gamma_ft T >> 1) overflow some sides: those fail (-inf)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                res = check_design(d.nominal(), margin=self.margin, travel=self.travel, sampled=False)
            names = list(res.names())
            rows.append([margin_decades(c.lhs, c.rhs, c.relation, self.margin) for c in res.conditions])
        self.evaluations += len(points)
        out = np.array(rows, dtype=float)
        if self.screen_sampled:
            names.append("sampled_loop_stable")
            out = np.concatenate([out, self._sampled(points)[:, None]], axis=1)
        if self.design.uncertainty is not None:
            extra_names, extra = self._uncertain(points)
            names += extra_names
            out = np.concatenate([out, extra], axis=1)
        return names, out

    def _sampled(self, points: list[dict[str, float]]) -> np.ndarray:
        """``sampled_loop_stable`` as check_design judges it, as a constraint: ``+inf`` where it holds,
        its (negative) margin ``-log10(radius)`` [decades] where it fails."""
        c = self.design.controller
        batch = {k: np.array([p[k] for p in points], dtype=float) for k in points[0]}
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            rho, _ = sampled_radius(self.design, self.choice, c.feedforward, batch, n_phases=N_SAMPLED_PHASES)
        return np.array([np.inf if r < 1.0 else margin_decades(r, 1.0, "<", 1.0) for r in rho], dtype=float)

    def _uncertain(self, points: list[dict[str, float]]) -> tuple[list[str], np.ndarray]:
        values = self.design.values()
        batch = {k: np.array([p.get(k, values[k]) for p in points]) for k in _VARIABLES}
        half = box_half_widths(self.design)
        pb = paper_bounds()
        f = numeric_function([pb["delta_x"], first_order_stiffness()[0], pb["kI_max"]])
        dx, stiff, kmax = np.moveaxis(np.broadcast_to(f({**values, **batch}), (len(points), 3)), -1, 0)
        exact = robust_bounds({**values, **batch}, half, phase=self.phase)
        loss = stiff - float(values["m"]) * exact.a1_min
        cols = [
            [margin_decades(a, b, "<", 1.0) for a, b in zip(dx, stiff, strict=True)],
            [margin_decades(a, b, "<", 1.0) for a, b in zip(batch["k_I"], kmax, strict=True)],
            [margin_decades(a, b, "<", 1.0) for a, b in zip(loss, stiff, strict=True)],
            [margin_decades(a, b, "<", 1.0) for a, b in zip(batch["k_I"], exact.kI_max, strict=True)],
        ]
        names = ["uncertainty_delta_x", "kI_robust", "uncertainty_delta_x_exact", "kI_robust_exact"]
        return names, np.array(cols, dtype=float).T


# --------------------------------------------------------------------- objectives
def _obj_margin(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    return -np.min(np.where(adj[None, :], margins, np.inf), axis=1)


def _obj_variance(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    values = design.values()
    batch = {k: np.array([p.get(k, values[k]) for p in pts]) for k in _VARIABLES}
    P = lyapunov_covariance("full").numeric({**values, **batch})
    vx = P[..., 0, 0]
    return np.where(vx > 0, np.log10(np.abs(vx)), np.inf)


def _obj_settling(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    values = {k: np.array([p.get(k, getattr(design.controller, k)) for p in pts]) for k in _VARIABLES}
    A = error_system(False).A_numeric(design_values(design, theta=0.0, **values))
    re = scaled_eigvals(A).real.max(axis=-1)
    return np.where(re < 0, np.log10(4.0 / np.abs(re)), np.inf)


def _obj_robust(design: Design, pts: list[dict], margins: np.ndarray, adj: np.ndarray) -> np.ndarray:
    if design.uncertainty is None:
        raise DesignError("objective", "'robust' needs a design with an uncertainty section")
    values = design.values()
    batch = {k: np.array([p.get(k, values[k]) for p in pts]) for k in _VARIABLES}
    half = box_half_widths(design)
    phase = resolve_phase(design, "auto")
    cap = min(64.0, box_validity_limit(design) * (1 - 1e-9))
    lo, hi = np.zeros(len(pts)), np.full(len(pts), cap)
    for _ in range(40):  # vectorized bisection on the box factor (exact robust test)
        mid = 0.5 * (lo + hi)
        h, _ = robust_hurwitz_min({**values, **batch}, half, phase=phase, factor=mid)
        ok = np.all(h > 0, axis=-1)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return -lo


@dataclass(frozen=True)
class Objective:
    """What :func:`~nanofb.analysis.design_gains` may optimize (``objective=name``).

    Parameters
    ----------
    name : str
    score : callable
        ``score(design, points, margins, adjustable) -> ndarray``: the value to
        minimize at each gain point (``points``: list of dicts; ``margins``:
        condition margins in decades, one row per point; ``adjustable``: mask of
        the conditions the gains change).
    report : callable
        Converts a minimized value to the reported one (e.g. undoes a log).
    description : str
        What the reported value is, with its unit.
    """

    name: str
    score: Callable[[Design, list[dict], np.ndarray, np.ndarray], np.ndarray]
    report: Callable[[float], float]
    description: str

    def __post_init__(self) -> None:
        if not self.name or not callable(self.score) or not callable(self.report):
            raise TypeError("an Objective needs a name and callable score and report")


#: The objectives ``design_gains(objective=...)`` selects from (extend with :func:`register_objective`).
OBJECTIVES: dict[str, Objective] = {}


def register_objective(objective: Objective) -> Objective:
    """Add ``objective`` to :data:`OBJECTIVES` under its name (replacing one of that name); returns it."""
    if not isinstance(objective, Objective):
        raise TypeError(f"expected an Objective, got {type(objective).__name__}")
    OBJECTIVES[objective.name] = objective
    return objective


for _objective in (
    Objective("margin", _obj_margin, lambda v: -v, "smallest margin of the adjustable conditions [decades]"),
    Objective("variance", _obj_variance, lambda v: 10.0**v, "stationary position variance V_x [nm**2]"),
    Objective("settling", _obj_settling, lambda v: 10.0**v, "slowest-pole settling time 4/|Re p| [s]"),
    Objective("robust", _obj_robust, lambda v: -v,
              "largest factor on the uncertainty box keeping robust stability"),
):
    register_objective(_objective)
del _objective


