"""The inequalities ``nanofb check`` evaluates: a table of names, relations and sources.

Both sides of every condition are derived in :mod:`nanofb.symbolic`
(:func:`~nanofb.symbolic.condition_sides`) and evaluated here by cached
lambdify; the ``*_exact`` conditions take the minimum of a derived expression
over the uncertainty set (:func:`~nanofb.symbolic.travel_worst_case`).
Derivations: ``docs/conditions.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from .._params import to_si
from ..symbolic import (
    GAIN_KEYS,
    calibration_limits,
    condition_sides,
    first_order_stiffness,
    lattice_residual_exprs,
    numeric_function,
    robust_condition_exprs,
    travel_worst_case,
)
from ._result import Condition
from ._rule import passes

__all__ = ["CONDITIONS", "evaluate_condition", "condition_names"]

_DOC = "nanofb: docs/conditions.md#"


@dataclass(frozen=True)
class _Spec:
    name: str
    relation: str
    unit: str  # internal unit of both sides
    source: str
    description: str
    uncertain: bool
    # values, travel -> (lhs, rhs, symbols both sides depend on) in internal units
    sides: Callable[[Mapping[str, float], float], tuple[float, float, frozenset]]


def _as_expr(x: object) -> sp.Basic:
    """A derived side as a sympy object; never parses text (a string is refused, not sympified)."""
    if isinstance(x, sp.Basic):
        return x
    if isinstance(x, int | float) and not isinstance(x, bool):
        return sp.Integer(x) if isinstance(x, int) else sp.Float(x)
    raise TypeError(f"a condition side must be a sympy expression, got {type(x).__name__}")


def _expr_sides(lhs: sp.Expr, rhs: sp.Expr) -> Callable:
    lhs, rhs = _as_expr(lhs), _as_expr(rhs)
    symbols = frozenset(x.name for x in (lhs.free_symbols | rhs.free_symbols))

    def sides(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
        # a division by zero means an infinite side (e.g. no lattice mismatch): allowed
        with np.errstate(divide="ignore"):
            out = numeric_function([lhs, rhs])({**values, "travel": travel})
        return float(out[0]), float(out[1]), symbols

    return sides


def _delta_x_exact(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
    ex = robust_condition_exprs()
    nominal, _ = first_order_stiffness()
    stiff = float(numeric_function(nominal)(values))
    wc = travel_worst_case(ex["ma1"], values, travel=travel)
    syms = frozenset(x.name for x in ex["ma1"].free_symbols) - {"theta", "theta_p"}
    return stiff - wc.value, stiff, syms


def _kI_robust_exact(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
    ex = robust_condition_exprs()
    syms = frozenset(x.name for x in ex["kI_star"].free_symbols) - {"theta", "theta_p"} | {"k_I"}
    a2_min = travel_worst_case(ex["a2v"], values, travel=travel).value
    if not a2_min > 0:  # a2 changes sign in the box: no k_I is robustly stable
        return float(values["k_I"]), math.nan, syms
    return float(values["k_I"]), travel_worst_case(ex["kI_star"], values, travel=travel).value, syms


_CALIBRATION_SYMBOLS = frozenset({"k_c", "Dk_c", "F_f0", "F_f1", "F_f2", "v_1", "a", "v_star",
                                  "k_x", "k_I", "Ts"})


def _feedforward(values: Mapping[str, float]) -> bool:
    """The law's feed-forward switch ``ff`` that ``check_design`` adds to the values (default on)."""
    return bool(values.get("ff", 1.0))


def _calibration_k_c(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
    lim = calibration_limits(values, feedforward=_feedforward(values), travel=travel)
    return abs(values["Dk_c"]) / values["k_c"], lim.kc_rel, _CALIBRATION_SYMBOLS


def _calibration_offset(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
    # worst sign: |delta| F with delta = Dk_c/(k_c (k_c + Dk_c)) largest at Dk_c = -|Dk_c|
    kc, dk = values["k_c"], abs(values["Dk_c"])
    F = abs(values["F_f0"] + values["F_f1"] * math.log(values["v_star"] / values["v_1"]))
    offset = dk * F / (kc * (kc - dk)) if dk < kc else math.inf
    limit = values.get("mean_error_max", values["a"] / 4.0)
    return offset, limit, frozenset({"k_c", "Dk_c", "F_f0", "F_f1", "v_1", "v_star"})


def _calibration_lattice(values: Mapping[str, float], travel: float) -> tuple[float, float, frozenset]:
    a, F2, dF, da = values["a"], values["F_f2"], abs(values["DF_f2"]), abs(values["Da"])
    stiff = values["k_c"] + values["k_x"]
    syms = frozenset({"F_f2", "DF_f2", "a", "Da", "k_c", "Dk_c", "k_x", "F_f0", "F_f1", "v_1", "v_star"})
    if not _feedforward(values):  # Prandtl-Tomlinson on the stiffest true lattice
        return 2 * math.pi * (F2 + dF) / (a - da) if da < a else math.inf, stiff, syms
    # the Da drift over the travel plus the k_c error's turn of the feed-forward phase, 2 pi |delta| F/a
    kc, dk = values["k_c"], abs(values["Dk_c"])
    F = abs(values["F_f0"] + values["F_f1"] * math.log(values["v_star"] / values["v_1"]))
    turn = 2 * math.pi * dk * F / (kc * (kc - dk) * a) if dk < kc else math.pi
    drift = min(math.pi, 2 * math.pi * travel * (1 / (a - da) - 1 / a) + turn) if da < a else math.pi
    res = numeric_function(lattice_residual_exprs()["residual"])
    worst = max(float(res({**values, "DF_f2": sgn * dF, "Da": -da, "drift": drift})) for sgn in (1.0, -1.0))
    return worst, stiff, syms


#: name, relation, internal unit, source, needs an uncertainty section, description
_EXPR_CONDITIONS: tuple[tuple[str, str, str, str, bool, str], ...] = (
    ("filtering", "<<", "1/s", "Filtering condition", False,
     "Window filter decays little over its window, gamma_ft << 1/T (the appendix's approximation)."),
    ("weak_noise_position", "<<", "nN**2*s", "Tiny fluctuation condition", False,
     "Stationary position variance V_x (paper model) small against a**2."),
    ("weak_noise_velocity", "<<", "nN**2*s", "Tiny fluctuation condition", False,
     "Stationary velocity variance V_v small against v***2 (needed to linearize ln v)."),
    ("kI_nominal", "<", "nN/(nm*s)", "kI without uncertainties", False,
     "Routh-Hurwitz of the nominal cubic: k_I below F_f1 (k_c + k_x)/(m v*)."),
    ("weak_noise_position_kI", "<<", "nN**2*s", _DOC + "weak-noise-with-the-integrator", False,
     "Exact stationary V_x with the integrator (Lyapunov of (dx, dv, q)) small against a**2."),
    ("estimator_loop_well_posed", "<", "nN/nm", _DOC + "estimator-loop-well-posed", False,
     "xhat = u(xhat) - Fhat/k_c has a unique solution for every Fhat: 2 pi F_f2/a < k_c + k_x."),
    ("filter_dc_gain", "<<", "nm", _DOC + "filter-dc-gain", False,
     "Static estimation bias (1 - H(0)) (F_f0 + F_f1 ln(v*/v_1))/k_c small against a/(2 pi)."),
    ("filter_lattice_tracking", "<<", "nm", _DOC + "filter-lattice-tracking", False,
     "Estimation error |1 - H(i 2 pi v*/a)| F_f2/k_c from the lattice compensation, small against a/(2 pi)."),
    ("measurement_noise", "<<", "nm", _DOC + "measurement-noise", False,
     "Standard deviation of xhat from the filtered force-measurement noise small against a/(2 pi)."),
    ("sampled_lattice_feedforward", "<<", "nN", _DOC + "sampled-lattice-feedforward", False,
     "The held lattice feed-forward drifts from the plant's lattice force by up to 2 pi F_f2 v* Ts/a "
     "per sample; small against F_f1, so the velocity stays in the linear range of ln v."),
    ("uncertainty_delta_x", "<", "nN/nm", "Bounds of the uncertainties", True,
     "The paper's first-order stiffness loss Delta_x below k_c + k_x."),
    ("uncertainty_F_f1", "<", "nN", "Bounds of the uncertainties", True,
     "Friction slope stays positive: |DF_f1| < F_f1."),
    ("kI_robust", "<", "nN/(nm*s)", "Upper bound of kI", True,
     "The paper's robust bound (F_f1 - |DF_f1|)(k_c + k_x - Delta_x)/(m v*)."),
    ("lattice_mismatch_travel", "<<", "nm", _DOC + "lattice-mismatch-travel", True,
     "Travel small against the travel over which Da drifts the plant lattice phase by 1 rad."),
)


@lru_cache(maxsize=1)
def _specs() -> dict[str, _Spec]:
    exprs = condition_sides()
    out = {
        name: _Spec(name, rel, unit, src, desc, unc, _expr_sides(*exprs[name]))
        for name, rel, unit, src, unc, desc in _EXPR_CONDITIONS
    }
    out["uncertainty_delta_x_exact"] = _Spec(
        "uncertainty_delta_x_exact", "<", "nN/nm", _DOC + "exact-robust-conditions",
        "Exact worst-case loss of m a1 over the box, theta and the drift over the travel, below k_c + k_x.",
        True, _delta_x_exact,
    )
    out["kI_robust_exact"] = _Spec(
        "kI_robust_exact", "<", "nN/(nm*s)", _DOC + "exact-robust-conditions",
        "k_I below the exact Hurwitz bound minimized over the box, theta and the drift over the travel.",
        True, _kI_robust_exact,
    )
    for name, unit, sides, desc in (
        ("calibration_k_c", "1", _calibration_k_c,
         "|Dk_c|/k_c below the largest calibration error of k_c the loop tolerates (monotonic estimate, "
         "loop stiffness on the biased estimate, estimator loop through the measured force)."),
        ("calibration_offset", "nm", _calibration_offset,
         "The mean offset |Dk_c| F(v*)/(k_c k_c') that the k_c error puts into xhat below mean_error_max."),
        ("calibration_lattice", "nN/nm", _calibration_lattice,
         "The lattice stiffness the feed-forward leaves (DF_f2, Da's phase drift over the travel and the "
         "k_c offset's phase turn), or without it the true lattice's, below k_c + k_x."),
    ):
        out[name] = _Spec(name, "<", unit, _DOC + "calibration-limits", desc, True, sides)
    return out


#: Condition names in evaluation order (the last nine need an uncertainty section).
CONDITIONS: tuple[str, ...] = (
    "filtering", "weak_noise_position", "weak_noise_velocity", "kI_nominal",
    "weak_noise_position_kI", "estimator_loop_well_posed", "filter_dc_gain", "filter_lattice_tracking",
    "measurement_noise", "sampled_lattice_feedforward",
    "uncertainty_delta_x", "uncertainty_F_f1", "kI_robust",
    "uncertainty_delta_x_exact", "kI_robust_exact", "lattice_mismatch_travel",
    "calibration_k_c", "calibration_offset", "calibration_lattice",
)


def condition_names(*, uncertain: bool) -> tuple[str, ...]:
    """Names evaluated for a design with (``uncertain=True``) or without an uncertainty section."""
    specs = _specs()
    return tuple(n for n in CONDITIONS if uncertain or not specs[n].uncertain)


def evaluate_condition(name: str, values: Mapping[str, float], *, margin: float, travel: float) -> Condition:
    """Evaluate one condition for design ``values`` (internal units), travel [nm]."""
    spec = _specs()[name]
    lhs, rhs, symbols = spec.sides(values, travel)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = float(np.float64(lhs) / np.float64(rhs))
    lhs_si, unit = to_si(lhs, spec.unit)
    rhs_si, _ = to_si(rhs, spec.unit)
    return Condition(
        name=name,
        passed=passes(lhs, rhs, spec.relation, margin),
        lhs=lhs_si,
        rhs=rhs_si,
        unit=unit,
        ratio=ratio,
        source=spec.source,
        relation=spec.relation,
        gain_dependent=bool(symbols & set(GAIN_KEYS)),
        description=spec.description,
    )
