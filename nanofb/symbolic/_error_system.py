"""The closed-loop error system, derived by sympy from the model equations.

Nothing here is typed in from the paper's appendices. The derivation starts
from

* the plant, ``Dynamical equations of the sample without defection`` with the
  *true* parameters ``p' = p + Dp`` and the lattice phase offset ``Dphi``::

      dx = v dt
      m dv = [k_c'(u - x) - F_f0' - F_f1' ln(v/v_1') - F_f2' sin(2 pi x/a' + Dphi)] dt + sqrt(D_xi) dW

* the law ``Real-time feedback control`` with the *nominal* parameters::

      u = x* + [F_f0 + F_f1 ln(v*/v_1) + F_f2 sin(2 pi xhat/a) - k_x (xhat - x*) - k_I q] / k_c

* the estimator model of the paper's appendix (``Asmptotical convergence of the
  position of the cantilever tip``), ``d(xhat - x) = -gamma_ft (xhat - x) dt``,
  and ``dq = (xhat - x*) dt``,

in the error coordinates ``dx = x - x*``, ``dv = v - v*``, ``dxhat = xhat - x``
and ``q``, with ``x* = v* t``. The trigonometric terms are written around the
phases ``theta = 2 pi x*/a`` and ``theta_p = 2 pi x*/a' + Dphi`` and the
vector field is differentiated at the origin.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike

from ._cache import disk_cached
from ._numeric import numeric_function
from ._routh import RouthArray, hurwitz_conditions, routh_array
from ._symbols import SYMBOLS, s, x_star

__all__ = ["ErrorSystem", "error_system", "lattice_phases", "closed_loop_drift", "KAPPA"]

STATES = sp.symbols("dx dv dxhat q", real=True)

#: ``kappa = (k_c + Dk_c)/k_c``: the true stiffness over the one the law divides by.
#: Kept as a symbol in :attr:`ErrorSystem.cubic_kappa` so that the terms the
#: paper drops (it sets ``kappa = 1``) can be identified.
KAPPA = sp.Symbol("kappa", positive=True)


def _true(name: str, uncertain: bool) -> sp.Expr:
    base = SYMBOLS[name]
    return base + SYMBOLS[f"D{name}"] if uncertain else base


def closed_loop_drift(uncertain: bool, *, split_kappa: bool = False) -> tuple[sp.Matrix, sp.Matrix]:
    """Drift ``f(X, x*)`` and noise input ``G`` of the closed loop in error coordinates.

    Parameters
    ----------
    uncertain : bool
        Plant with the true parameters ``p + Dp`` and phase offset ``Dphi``
        (controller nominal), or the nominal plant.
    split_kappa : bool, optional
        Write the pushing force as ``kappa k_c (u - x*) - k_c' (x - x*)`` with
        the symbol :data:`KAPPA` (an identity once ``kappa = k_c'/k_c``).

    Returns
    -------
    f : sympy.Matrix
        4x1, ``d(dx, dv, dxhat, q)/dt`` without noise, in terms of the states,
        the parameters and ``x_star``.
    G : sympy.Matrix
        4x1 noise input (``dX = f dt + G dW``).
    """
    S = SYMBOLS
    dx, dv, dxhat, q = STATES
    x = x_star + dx
    v = S["v_star"] + dv
    xhat = x + dxhat
    # control law, nominal parameters
    u = x_star + (
        S["F_f0"] + S["F_f1"] * sp.log(S["v_star"] / S["v_1"]) + S["F_f2"] * sp.sin(2 * sp.pi * xhat / S["a"])
        - S["k_x"] * (xhat - x_star) - S["k_I"] * q
    ) / S["k_c"]
    k_c, F_f0, F_f1 = _true("k_c", uncertain), _true("F_f0", uncertain), _true("F_f1", uncertain)
    F_f2, v_1, a = _true("F_f2", uncertain), _true("v_1", uncertain), _true("a", uncertain)
    phi = S["Dphi"] if uncertain else 0
    push = KAPPA * S["k_c"] * (u - x_star) - k_c * dx if split_kappa else k_c * (u - x)
    force = push - F_f0 - F_f1 * sp.log(v / v_1) - F_f2 * sp.sin(2 * sp.pi * x / a + phi)
    f = sp.Matrix([
        v - S["v_star"],                      # d(x - x*)/dt
        force / S["m"],                       # d(v - v*)/dt, v* constant
        -S["gamma_ft"] * dxhat,               # estimator model of the appendix
        xhat - x_star,                        # dq/dt
    ])
    G = sp.Matrix([0, sp.sqrt(S["D_xi"]) / S["m"], 0, 0])
    return f, G


def _phase_subs(expr: sp.Expr, uncertain: bool) -> sp.Expr:
    """Rewrite sin/cos of ``2 pi x*/a (+ ...)`` in the phases theta, theta_p."""
    S = SYMBOLS
    ctrl = 2 * sp.pi * x_star / S["a"]
    plant = 2 * sp.pi * x_star / _true("a", uncertain) + (S["Dphi"] if uncertain else 0)

    def repl(arg: sp.Expr) -> sp.Expr:
        for phase, sym in ((ctrl, S["theta"]), (plant, S["theta_p"] if uncertain else S["theta"])):
            rest = sp.cancel(arg - phase)
            if x_star not in rest.free_symbols:
                return sym + rest
        raise ValueError(f"unexpected trigonometric argument {arg}")

    return expr.replace(
        lambda e: isinstance(e, sp.sin | sp.cos) and x_star in e.free_symbols,
        lambda e: e.func(repl(e.args[0])),
    )


@dataclass(frozen=True)
class ErrorSystem:
    """Linearization ``d(dX) = (A dX + w0) dt + G dW`` of the closed loop at the origin.

    Attributes
    ----------
    uncertain : bool
        Whether the plant carries the uncertainties (controller nominal).
    states : tuple of sympy.Symbol
        ``(dx, dv, dxhat, q)``.
    A : sympy.Matrix
        4x4 Jacobian at the origin; depends on ``theta`` (and ``theta_p``).
    w0 : sympy.Matrix
        4x1 drift at the origin (zero in the nominal case).
    G : sympy.Matrix
        4x1 noise input, ``sqrt(D_xi)/m`` in the ``dv`` row.
    charpoly : sympy.Poly
        ``det(s I - A)`` in ``s``.
    cubic : tuple
        ``(1, a2, a1, a0)`` with ``charpoly == (s + gamma_ft) * cubic``.
    cubic_kappa : tuple
        The same with ``kappa = (k_c + Dk_c)/k_c`` kept as the symbol :data:`KAPPA`.
    """

    uncertain: bool
    states: tuple
    A: sp.Matrix
    w0: sp.Matrix
    G: sp.Matrix
    charpoly: sp.Poly
    cubic: tuple
    cubic_kappa: tuple

    @cached_property
    def routh(self) -> RouthArray:
        """Routh array of the cubic."""
        return _routh_of(self.cubic)

    @cached_property
    def hurwitz(self) -> tuple[sp.Expr, ...]:
        """``(a2, (a1 a2 - a0)/a2, a0)``: all > 0 iff the cubic is Hurwitz."""
        return _hurwitz_of(self.cubic)

    # ------------------------------------------------------------- numeric
    def A_numeric(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """``A`` at ``values`` (parameters plus ``theta``/``theta_p``); shape ``(..., 4, 4)``."""
        return numeric_function(self.A)(values)

    def w0_numeric(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """``w0`` at ``values``; shape ``(..., 4)``."""
        return numeric_function(list(self.w0))(values)

    def G_numeric(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """``G`` at ``values``; shape ``(..., 4)``."""
        return numeric_function(list(self.G))(values)

    def cubic_numeric(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """Cubic coefficients ``(1, a2, a1, a0)`` at ``values``; shape ``(..., 4)``."""
        return numeric_function(list(self.cubic))(values)

    def hurwitz_numeric(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """:attr:`hurwitz` at ``values``; shape ``(..., 3)``."""
        return numeric_function(list(self.hurwitz))(values)


@disk_cached
def error_system(uncertain: bool = False) -> ErrorSystem:
    """Derive the linearized closed-loop error system (cached).

    Parameters
    ----------
    uncertain : bool, optional
        ``False``: nominal plant. ``True``: true plant = nominal + ``D*`` with
        the phase offset ``Dphi``; the controller keeps the nominal values.

    Returns
    -------
    ErrorSystem

    Examples
    --------
    >>> from nanofb.symbolic import error_system
    >>> es = error_system()
    >>> es.cubic[3]
    k_I/m
    """
    f, G = closed_loop_drift(uncertain, split_kappa=True)
    at0 = dict.fromkeys(STATES, 0)
    kappa = (SYMBOLS["k_c"] + SYMBOLS["Dk_c"]) / SYMBOLS["k_c"] if uncertain else sp.S.One
    J = f.jacobian(sp.Matrix(STATES)).subs(at0)
    if not uncertain:
        J = J.subs(KAPPA, 1)
    A_kappa = J.applyfunc(lambda e: _tidy(_phase_subs(e, uncertain)))
    A = A_kappa.applyfunc(lambda e: _tidy(e.subs(KAPPA, kappa)))
    w0 = f.subs(at0).applyfunc(
        lambda e: _tidy(sp.expand_log(_phase_subs(e, uncertain).subs(KAPPA, kappa), force=True))
    )
    charpoly = sp.Poly(A.charpoly(s).as_expr(), s)  # Berkowitz: division free
    cubic = _cubic(charpoly)
    cubic_kappa = _cubic(sp.Poly(A_kappa.charpoly(s).as_expr(), s))
    return ErrorSystem(uncertain, STATES, A, w0, G, charpoly, cubic, cubic_kappa)


@disk_cached
def _hurwitz_of(cubic: tuple) -> tuple[sp.Expr, ...]:
    """:func:`hurwitz_conditions` of a derived cubic (cached by content)."""
    return hurwitz_conditions(cubic)


@disk_cached
def _routh_of(cubic: tuple) -> RouthArray:
    """:func:`routh_array` of a derived cubic (cached by content)."""
    return routh_array(cubic)


def _tidy(expr: sp.Expr) -> sp.Expr:
    """Rational simplification grouped by the lattice terms (no trigsimp: fast)."""
    num, den = sp.fraction(sp.cancel(sp.together(expr)))
    trig = [sp.cos(SYMBOLS["theta"]), sp.cos(SYMBOLS["theta_p"]), sp.sin(SYMBOLS["theta"]),
            sp.sin(SYMBOLS["theta_p"])]
    return sp.collect(sp.factor_terms(num), trig) / sp.factor(den)


def _cubic(charpoly: sp.Poly) -> tuple:
    """``charpoly / (s + gamma_ft)``, each coefficient tidied (must divide exactly)."""
    quotient, remainder = sp.div(charpoly, sp.Poly(s + SYMBOLS["gamma_ft"], s))
    if not remainder.is_zero:
        raise ArithmeticError("characteristic polynomial lacks the factor (s + gamma_ft)")
    coeffs = [_tidy(c) for c in quotient.all_coeffs()]
    if coeffs[0] != 1:
        raise ArithmeticError(f"cubic is not monic: {coeffs[0]}")
    return tuple(coeffs)


def lattice_phases(values: Mapping[str, ArrayLike], x_star_value: ArrayLike) -> dict[str, np.ndarray]:
    """Phases ``theta = 2 pi x*/a`` and ``theta_p = 2 pi x*/(a + Da) + Dphi`` at ``x*``.

    Parameters
    ----------
    values : mapping
        Parameters (``a``, and ``Da``/``Dphi``, taken as 0 if absent).
    x_star_value : array_like
        Desired position(s) ``x*`` [nm].

    Returns
    -------
    dict
        ``values`` extended by ``theta`` and ``theta_p`` (broadcast arrays).
    """
    S = SYMBOLS
    exprs = [2 * sp.pi * x_star / S["a"], 2 * sp.pi * x_star / (S["a"] + S["Da"]) + S["Dphi"]]
    full = {"Da": 0.0, "Dphi": 0.0, **values, "x_star": x_star_value}
    theta, theta_p = np.moveaxis(numeric_function(exprs)(full), -1, 0)
    return {**values, "theta": theta, "theta_p": theta_p}
