"""Calibration limits: the largest errors in ``k_c``, ``a`` and ``F_f2`` a force-feedback loop tolerates.

The tip position is never measured. The estimators infer it from the base position ``u`` and the
measured force ``F_m = k_c' (u - x)`` (true stiffness ``k_c' = k_c + Dk_c``) through the nominal
``k_c``: ``xhat = u - F_m/k_c``. In steady sliding the true plant balances
``k_c' (u - x) = F + F_f2 sin(2 pi x/a)`` (``F`` the mean friction at ``v*``), so, eliminating ``u``,

    xhat - x = -delta (F + F_f2 sin(2 pi x/a)),   delta = Dk_c/(k_c k_c'),

whatever the controller (:func:`calibration_exprs`, ``"offset"``). Three things follow
(derivations: ``docs/conditions.md#calibration-limits``):

* **static** (integral action holds ``xhat`` on ``x*``): the tip follows a smooth orbit only while
  ``x -> xhat`` is monotonic, ``d xhat/dx = 1 - delta (2 pi F_f2/a) cos > 0`` at every phase;
* **loop stiffness** (the proportional loop ``k_c du = g dxhat``, ``g = ff (2 pi F_f2/a) cos - k_x``,
  acting on the biased estimate): the tip's total stiffness
  ``S = k_c' (k_c - g)/(k_c + eps g) + (2 pi F_f2/a) cos`` stays positive at every phase;
* **estimator loop** (``xhat_k`` uses the held ``u_{k-1}``, and ``u_k`` uses ``xhat_k``): the
  sample-to-sample gain ``-eps g_s/k_c`` through the measured force, ``g_s = g - k_I Ts/2``, stays
  inside the unit circle;

plus the **offset** ``delta F`` that no loop acting on ``xhat`` can remove, judged against the spec's
``mean_error_max``; with the feed-forward on, the same offset turns the law's lattice phase
``2 pi xhat/a`` behind the plant's by ``2 pi delta F/a`` (**feed-forward phase**). Likewise
the lattice force the law cancels drifts in phase by the lattice force the law cancels drifts in phase by
``2 pi L |1/(a + Da) - 1/a|`` over a travel ``L`` and differs in amplitude by ``DF_f2``: the residual
stiffness ``|K' exp(i Delta) - K|`` (``K = 2 pi F_f2/a``) must stay below the loop's ``k_c + k_x``
(:func:`lattice_residual_exprs`). Without it the law has no lattice model: only the
Prandtl-Tomlinson bound ``2 pi F_f2'/a' < k_c + k_x`` remains.

Each limit is a root in ``eps = Dk_c/k_c`` (or ``Delta``) of a derived expression, solved here by
sympy; :func:`calibration_limits` evaluates the roots over the lattice phase and intersects them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ._cache import disk_cached
from ._conditions import solve_linear
from ._numeric import numeric_function
from ._symbols import SYMBOLS

__all__ = [
    "EPS",
    "PHASE_COS",
    "LOOP_GAIN",
    "FF",
    "CalibrationLimits",
    "calibration_exprs",
    "lattice_residual_exprs",
    "calibration_limits",
]

S = SYMBOLS
#: Relative error of the stiffness, ``eps = Dk_c/k_c``.
EPS = sp.Symbol("eps_kc", real=True)
#: Cosine of the lattice phase ``2 pi x/a`` along the sliding orbit.
PHASE_COS = sp.Symbol("cos_phase", real=True)
#: Gain of the law on the estimate, ``kappa`` in ``k_c du = (ff K cos - kappa) dxhat``.
LOOP_GAIN = sp.Symbol("kappa_loop", nonnegative=True)
#: Feed-forward switch of the law: 1 on, 0 off.
FF = sp.Symbol("ff", nonnegative=True)
#: Phase drift of the plant's lattice against the law's over the travel [rad].
DRIFT = sp.Symbol("drift", nonnegative=True)

_PHASE_GRID = np.cos(np.linspace(0.0, np.pi, 721))


@disk_cached
def calibration_exprs() -> dict[str, sp.Expr]:
    """The estimate's calibration error and the three stability expressions, derived.

    Returns
    -------
    dict of str to sympy.Expr
        ``"offset"``: ``xhat - x`` on the sliding orbit (function of ``x``); ``"slope"``:
        ``d xhat/dx`` there (``cos_phase`` for the lattice cosine); ``"stiffness"``: the tip's total
        stiffness under the law ``k_c du = g dxhat`` with ``g = ff K cos_phase - kappa_loop``;
        ``"loop_gain"``: the gain ``d xhat/du`` times ``g/k_c`` of the estimator/law loop;
        ``"eps_slope"``, ``"eps_stiffness"``: the root in ``eps_kc`` of ``slope`` and ``stiffness``;
        ``"eps_loop"``, ``"eps_loop_minus"``: the roots of ``loop_gain = +1`` and ``-1``
        (``eps = -k_c/g`` and ``k_c/g``); ``"ff_phase"``: the mean lag ``2 pi delta F/a`` of the
        feed-forward's lattice phase behind the plant's; ``"eps_ff_phase"``, ``"eps_ff_phase_minus"``:
        the roots of ``ff_phase = +drift`` and ``-drift``.
        Everything in ``eps_kc = Dk_c/k_c`` (``Dk_c`` eliminated).
    """
    k_c, F_f2, a = S["k_c"], S["F_f2"], S["a"]
    x, u, F = sp.symbols("x u F_mean", real=True)
    du, dx = sp.symbols("du dx", real=True)
    k_true = k_c * (1 + EPS)
    lattice = F_f2 * sp.sin(2 * sp.pi * x / a)
    u_slide = sp.solve(sp.Eq(k_true * (u - x), F + lattice), u)[0]   # plant in steady sliding
    estimate = u - k_true * (u - x) / k_c                              # xhat = u - F_m/k_c
    xhat_orbit = estimate.subs(u, u_slide)
    offset = sp.simplify(xhat_orbit - x)
    cos_sub = {sp.cos(2 * sp.pi * x / a): PHASE_COS}
    slope = sp.simplify(sp.diff(xhat_orbit, x).subs(cos_sub))
    # the law's response to the estimate: k_c du = g dxhat, with dxhat from the estimator's own map
    g = FF * 2 * sp.pi * F_f2 / a * PHASE_COS - LOOP_GAIN
    dxhat = sp.diff(estimate, u) * du + sp.diff(estimate, x) * dx
    du_dx = sp.solve(sp.Eq(k_c * du, g * dxhat), du)[0] / dx
    stiffness = sp.simplify(k_true * (1 - du_dx) + 2 * sp.pi * F_f2 / a * PHASE_COS)
    loop_gain = sp.simplify(sp.diff(estimate, u) * g / k_c)
    eps_loop = [sp.simplify(sp.solve(sp.Eq(loop_gain, side), EPS)[0]) for side in (1, -1)]
    # the feed-forward sin(2 pi xhat/a) lags the plant's lattice by the mean of 2 pi (x - xhat)/a
    mean_offset = offset.subs(lattice, 0)
    ff_phase = sp.simplify(-2 * sp.pi * mean_offset / a)
    eps_ff = [solve_linear(ff_phase - side * DRIFT, EPS) for side in (1, -1)]
    return {
        "offset": offset,
        "slope": slope,
        "stiffness": stiffness,
        "loop_gain": loop_gain,
        "eps_slope": solve_linear(slope, EPS),
        "eps_stiffness": solve_linear(stiffness, EPS),
        "eps_loop": eps_loop[0],
        "eps_loop_minus": eps_loop[1],
        "ff_phase": ff_phase.subs(x, 0),
        "eps_ff_phase": eps_ff[0].subs(x, 0),
        "eps_ff_phase_minus": eps_ff[1].subs(x, 0),
    }


@disk_cached
def lattice_residual_exprs() -> dict[str, sp.Expr]:
    """The lattice force the feed-forward leaves, as a stiffness, and the travel and ``DF_f2`` it allows.

    Returns
    -------
    dict of str to sympy.Expr
        ``"residual"``: amplitude ``|K' exp(i drift) - K|`` of ``(2 pi/a)`` times the residual lattice
        force, ``K = 2 pi F_f2/a``, ``K' = 2 pi (F_f2 + DF_f2)/(a + Da)``; ``"drift_max"``: the drift
        at which ``residual = k_c + k_x`` with ``DF_f2 = Da = 0`` in the amplitude (``pi`` when the
        loop is stiffer than ``2 K``: no limit); ``"Da_max"``: the ``|Da|`` whose worst-sign drift over
        ``travel`` is ``drift_max``; ``"DF_f2_max"``: ``(k_c + k_x) a/(2 pi)`` (the residual without
        drift, feed-forward on); ``"DF_f2_max_off"``: ``(k_c + k_x) a/(2 pi) - F_f2`` (feed-forward off,
        Prandtl-Tomlinson on the true plant).
    """
    k_c, k_x, F_f2, a, Da, DF_f2 = S["k_c"], S["k_x"], S["F_f2"], S["a"], S["Da"], S["DF_f2"]
    travel = sp.Symbol("travel", positive=True)
    K = 2 * sp.pi * F_f2 / a
    K_true = 2 * sp.pi * (F_f2 + DF_f2) / (a + Da)
    re = K_true * sp.cos(DRIFT) - K
    im = K_true * sp.sin(DRIFT)
    residual = sp.sqrt(sp.expand(re**2 + im**2))
    stiff = k_c + k_x
    # residual = stiff at DF_f2 = Da = 0: 2 K sin(drift/2) = stiff
    drift_max = 2 * sp.asin(sp.Min(1, stiff / (2 * K)))
    # worst sign Da < 0: drift = 2 pi L (1/(a - |Da|) - 1/a) = drift_max, solved for |Da|
    dA = sp.Symbol("absDa", positive=True)
    Da_max = sp.solve(sp.Eq(2 * sp.pi * travel * (1 / (a - dA) - 1 / a), DRIFT), dA)[0]
    return {
        "residual": residual,
        "drift_max": drift_max,
        "Da_max": sp.simplify(Da_max),
        "DF_f2_max": stiff * a / (2 * sp.pi),
        "DF_f2_max_off": stiff * a / (2 * sp.pi) - F_f2,
    }


@dataclass(frozen=True)
class CalibrationLimits:
    """The calibration errors a loop tolerates (relative numbers; ``inf`` for no limit).

    Attributes
    ----------
    kc_low, kc_high : float
        ``Dk_c/k_c`` must lie in ``(-kc_low, kc_high)``.
    kc_binding : str
        Which limit gives the tighter side: ``"static"`` (monotonic estimate), ``"stiffness"``
        (the proportional loop on the biased estimate), ``"estimator_loop"`` (sample to sample),
        ``"feedforward_phase"`` (the offset turns the feed-forward's lattice phase until its residual
        stiffness reaches ``k_c + k_x``) or ``"offset"`` (the mean error the calibration leaves).
    kc_by : dict
        Each limit alone: name -> symmetric ``|Dk_c|/k_c`` bound.
    offset_per_eps : float
        ``|x - xhat|`` mean offset per unit ``|eps|`` to first order, ``F/k_c`` [nm].
    a_rel : float
        ``|Da|/a`` the feed-forward tolerates over the travel (``inf`` without feed-forward unless
        the Prandtl-Tomlinson bound limits it).
    F_f2_rel : float
        ``|DF_f2|/F_f2`` tolerated.
    """

    kc_low: float
    kc_high: float
    kc_binding: str
    kc_by: dict[str, float]
    offset_per_eps: float
    a_rel: float
    F_f2_rel: float

    @property
    def kc_rel(self) -> float:
        """The symmetric bound ``|Dk_c|/k_c`` (a box ``[-|Dk_c|, |Dk_c|]`` is judged by it)."""
        return min(self.kc_low, self.kc_high)


def _eps_interval(roots: np.ndarray) -> tuple[float, float]:
    """``(low, high)``: the admissible interval of eps around 0 from its boundary roots."""
    r = np.asarray(roots, dtype=float).ravel()
    r = r[np.isfinite(r)]
    pos, neg = r[r > 0], r[r < 0]
    return (float(-neg.max()) if neg.size else math.inf, float(pos.min()) if pos.size else math.inf)


def calibration_limits(values: Mapping[str, float], *, feedforward: bool, travel: float,
                       mean_error_max: float | None = None, integral: bool = True) -> CalibrationLimits:
    """Evaluate the calibration limits of one loop structure (internal units).

    Parameters
    ----------
    values : mapping
        Design values (:meth:`nanofb.Design.values`): ``k_c``, ``F_f0``, ``F_f1``, ``F_f2``, ``v_1``,
        ``a``, ``v_star``, ``k_x``, ``k_I``, ``Ts``.
    feedforward : bool
        The law's lattice feed-forward.
    travel : float
        Scan length [nm] over which the lattice phase may drift.
    mean_error_max : float, optional
        The spec's mean-error limit [nm]; with it the offset ``|delta| F`` is one of the ``k_c`` limits.
    integral : bool
        The law has integral action (``k_I > 0``: the static limit applies).

    Returns
    -------
    CalibrationLimits
    """
    ex = calibration_exprs()
    v = {k: float(val) for k, val in values.items()}
    ff = 1.0 if feedforward else 0.0
    common = {**v, "ff": ff, "cos_phase": _PHASE_GRID}
    by: dict[str, tuple[float, float]] = {}
    if integral and v.get("k_I", 0.0) > 0:
        by["static"] = _eps_interval(numeric_function(ex["eps_slope"])(common))
    at_kx = {**common, "kappa_loop": v["k_x"]}
    if np.all(numeric_function(ex["stiffness"])({**at_kx, "eps_kc": 0.0}) > 0):
        by["stiffness"] = _eps_interval(numeric_function(ex["eps_stiffness"])(at_kx))
    else:  # the loop is not stiff enough even when calibrated (Prandtl-Tomlinson without feed-forward)
        by["stiffness"] = (0.0, 0.0)
    kappa_s = v["k_x"] + 0.5 * v.get("Ts", 0.0) * v.get("k_I", 0.0)
    with np.errstate(divide="ignore"):
        eps_loop = numeric_function([ex["eps_loop"], ex["eps_loop_minus"]])({**common, "kappa_loop": kappa_s})
    by["estimator_loop"] = _eps_interval(eps_loop)
    F = v["F_f0"] + v["F_f1"] * math.log(v["v_star"] / v["v_1"])
    lat = lattice_residual_exprs()
    if feedforward and v["F_f2"] > 0 and F != 0:
        # the offset turns the feed-forward's phase: its residual lattice stiffness below k_c + k_x
        drift = float(numeric_function(lat["drift_max"])(v))
        roots = numeric_function([ex["eps_ff_phase"], ex["eps_ff_phase_minus"]])({**v, "drift": drift,
                                                                                    "F_mean": F})
        by["feedforward_phase"] = _eps_interval(roots)
    per_eps = abs(F) / v["k_c"]
    if mean_error_max is not None and per_eps > 0:
        # |delta| F = |eps| F/(k_c (1 + eps)) <= mean_error_max, both signs
        r = mean_error_max / per_eps
        by["offset"] = (r / (1 + r), r / (1 - r) if r < 1 else math.inf)
    low = min(lo for lo, _ in by.values())
    high = min(hi for _, hi in by.values())
    binding = min(by, key=lambda k: min(by[k]))
    stiff = v["k_c"] + v["k_x"]
    K = 2 * math.pi * v["F_f2"] / v["a"]
    if feedforward:
        drift = float(numeric_function(lat["drift_max"])(v))
        a_rel = float(numeric_function(lat["Da_max"])({**v, "drift": drift, "travel": travel})) / v["a"] \
            if drift < math.pi else math.inf
        F_f2_rel = float(numeric_function(lat["DF_f2_max"])(v)) / v["F_f2"] if v["F_f2"] > 0 else math.inf
    else:  # Prandtl-Tomlinson on the true lattice: 2 pi (F_f2 + DF_f2)/(a + Da) < k_c + k_x
        a_rel = max(0.0, 1.0 - K / stiff) if K > 0 else math.inf
        F_f2_rel = max(0.0, float(numeric_function(lat["DF_f2_max_off"])(v)) / v["F_f2"]) \
            if v["F_f2"] > 0 else math.inf
    return CalibrationLimits(kc_low=low, kc_high=high, kc_binding=binding,
                             kc_by={k: min(lo, hi) for k, (lo, hi) in by.items()}, offset_per_eps=per_eps,
                             a_rel=a_rel, F_f2_rel=F_f2_rel)
