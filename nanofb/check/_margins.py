"""Gain, phase and disk margins of the sampled loop, and the ``[spec]`` conditions on them.

The loop is broken at the plant input: the held command ``u_k`` drives the plant, the reading and
the estimator's ``u_prev`` input, and the controller returns the next command. From the one-sample
closed-loop map ``X_{k+1} = M X_k`` of :func:`nanofb.estimators.frozen_maps`, whose last state is
the held command, the loop is ``L(z) = -z^-1 (c (zI - A)^-1 b + d)`` with ``A, b, c, d`` the blocks
of ``M`` (``1 + L = 0`` exactly at the eigenvalues of ``M``), the loop that
:func:`nanofb.analysis.loop_transfer` hands to python-control, at each frozen lattice phase.

Definitions (docs/conditions.md#sampled-margins), on ``L(e^{j theta})``, ``theta = omega Ts`` in
``[1e-10, pi]``:

* gain margin [dB]: ``1 + k L`` turns unstable only where ``k = -1/L`` is real and positive, at a
  phase crossing; with ``k_up`` the smallest such ``k > 1`` and ``k_lo`` the largest ``k < 1``, the
  margin is ``min(20 log10 k_up, -20 log10 k_lo)`` (``inf``: no crossing);
* phase margin [deg]: the smallest rotation ``|arg(-L)|`` at a gain crossing ``|L| = 1``;
* disk margin (symmetric, skew 0): ``alpha = 1/max|S - 1/2|``, ``S = 1/(1 + L)`` (Seiler, Packard,
  Gahinet 2020; python-control's ``disk_margins(L, omega, skew=0)``).

A closed loop that is unstable (spectral radius of ``M`` >= 1) has margin 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import matrix_balance, schur, solve_triangular
from scipy.optimize import brentq, minimize_scalar

from .._params import MARGIN_NAMES, Design
from ..estimators import EstimatorChoice, FeedbackLaw, estimator_choice, frozen_maps
from ._result import Condition
from ._rule import passes

__all__ = ["LoopMargins", "loop_margins", "sampled_margins", "margin_conditions", "MARGIN_UNITS"]

#: Unit of each margin (the ``[spec]`` key's internal unit).
MARGIN_UNITS = {"gain_margin": "dB", "phase_margin": "deg", "disk_margin": "1"}
#: Lowest normalized frequency ``omega Ts`` evaluated (an integrator's pole sits at ``theta = 0``).
THETA_MIN = 1e-10
_GRID = 1500


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one discrete loop: ``gain_margin`` [dB], ``phase_margin`` [deg], ``disk_margin`` [1].

    ``stable``: the closed loop ``1 + L`` at the nominal gain is stable (else every margin is 0).
    """

    gain_margin: float
    phase_margin: float
    disk_margin: float
    stable: bool

    def value(self, name: str) -> float:
        """The margin named ``name`` (one of :data:`nanofb._params.MARGIN_NAMES`)."""
        return float(getattr(self, name))


def _response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float) -> Callable[[np.ndarray], np.ndarray]:
    """``theta -> C (e^{j theta} I - A)^-1 B + D`` on a balanced complex Schur form (back substitution
    vectorized over the frequencies: stable for the window filter's nilpotent shift register too)."""
    _, (s, _) = matrix_balance(A, permute=False, separate=True)
    T, Z = schur(A * (s[None, :] / s[:, None]), output="complex")
    b = Z.conj().T @ (B.ravel() / s)
    c = (C.ravel() * s) @ Z
    n = T.shape[0]

    def resp(theta: np.ndarray) -> np.ndarray:
        z = np.exp(1j * np.atleast_1d(np.asarray(theta, dtype=float)))
        if z.size == 1:  # one frequency (root refinement): LAPACK's triangular solve
            try:
                return np.array([c @ solve_triangular(z[0] * np.eye(n) - T, b) + D])
            except np.linalg.LinAlgError:  # on a pole (an integrator at theta = 0): no finite value
                return np.array([complex(np.inf, 0.0)])
        x = np.zeros((n, z.size), dtype=complex)
        for i in range(n - 1, -1, -1):
            x[i] = (b[i] + T[i, i + 1:] @ x[i + 1:]) / (z - T[i, i])
        return c @ x + D

    return resp


def loop_margins(A: Any, B: Any, C: Any, D: Any = 0.0) -> LoopMargins:
    """Margins of the SISO discrete loop ``L(z) = C (zI - A)^-1 B + D`` (negative feedback, ``1 + L``).

    Parameters
    ----------
    A, B, C, D : array_like
        A realization of ``L`` (``n x n``, ``n x 1``, ``1 x n``, scalar).

    Returns
    -------
    LoopMargins
        As defined in the module docstring.

    References
    ----------
    P. Seiler, A. Packard, P. Gahinet, "An Introduction to Disk Margins", IEEE Control Systems
    Magazine 40(5), 78-95 (2020).

    Examples
    --------
    >>> m = loop_margins([[0.5]], [[1.0]], [[0.4]])  # L = 0.4/(z - 0.5): L(-1) = -0.4/1.5
    >>> round(m.gain_margin, 6), m.phase_margin, m.stable  # 20 log10(3.75), no gain crossing
    (11.480625, inf, True)
    """
    A, B, C = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (A, B, C))
    d = float(np.asarray(D, dtype=float).reshape(()))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        Acl = A - B @ C / (1.0 + d)
        finite = bool(np.all(np.isfinite(Acl)))
        poles = np.linalg.eigvals(Acl) if finite else np.array([np.inf])
    if not (finite and np.max(np.abs(poles)) < 1.0):
        return LoopMargins(0.0, 0.0, 0.0, False)
    L = _response(A, B, C, d)
    ang = np.abs(np.angle(np.concatenate([poles, np.linalg.eigvals(A)])))
    theta = np.unique(np.clip(np.concatenate([np.geomspace(THETA_MIN, math.pi, _GRID), ang, [math.pi]]),
                              THETA_MIN, math.pi))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        Lg = L(theta)
    return LoopMargins(_gain_margin(L, theta, Lg), _phase_margin(L, theta, Lg), _disk_margin(L, theta, Lg),
                       True)


def _roots(f: Callable[[float], float], theta: np.ndarray, values: np.ndarray) -> list[float]:
    """Roots of ``f`` refined by Brent's method in every grid cell where ``values`` changes sign."""
    ok = np.isfinite(values)
    cells = np.nonzero(ok[:-1] & ok[1:] & (np.sign(values[:-1]) * np.sign(values[1:]) <= 0))[0]
    out = []
    for i in cells:
        lo, hi = theta[i], theta[i + 1]
        out.append(lo if values[i] == 0 else hi if values[i + 1] == 0 else
                   brentq(f, lo, hi, xtol=1e-14 * hi, rtol=1e-13))
    return out


def _gain_margin(L: Callable, theta: np.ndarray, Lg: np.ndarray) -> float:
    ks = []  # theta = 0 and pi: L is real there (a real system), crossings that a sign test misses
    for t in [0.0, *_roots(lambda t: float(L(t)[0].imag), theta, Lg.imag), math.pi]:
        v = L(t)[0]
        if np.isfinite(v) and v.real < 0:
            ks.append(-1.0 / v.real)
    up = min((k for k in ks if k > 1.0), default=math.inf)
    lo = max((k for k in ks if k < 1.0), default=0.0)
    db = min(20.0 * math.log10(up) if math.isfinite(up) else math.inf,
             -20.0 * math.log10(lo) if lo > 0 else math.inf)
    return 0.0 if any(k == 1.0 for k in ks) else db


def _phase_margin(L: Callable, theta: np.ndarray, Lg: np.ndarray) -> float:
    pm = [abs(math.degrees(float(np.angle(-L(t)[0]))))
          for t in _roots(lambda t: float(np.log(abs(L(t)[0]))), theta, np.log(np.abs(Lg)))]
    return min(pm, default=math.inf)


def _disk_margin(L: Callable, theta: np.ndarray, Lg: np.ndarray) -> float:
    def dist(t: float) -> float:
        return float(abs(1.0 / (1.0 + L(t)[0]) - 0.5))

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        g = np.abs(1.0 / (1.0 + Lg) - 0.5)
    g = np.where(np.isfinite(g), g, 0.5)  # |L| -> inf (the integrator): S -> 0
    i = int(np.argmax(g))
    peak = float(g[i])
    lo, hi = theta[max(i - 1, 0)], theta[min(i + 1, theta.size - 1)]
    if hi > lo:
        r = minimize_scalar(lambda t: -dist(t), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-12 * hi})
        peak = max(peak, -float(r.fun))
    return 1.0 / peak


def sampled_margins(design: Design, *, choice: EstimatorChoice | None = None,
                    n_phases: int = 8) -> tuple[LoopMargins, ...]:
    """Margins of ``design``'s sampled loop at ``n_phases`` frozen lattice phases over ``[0, 2 pi)``.

    Parameters
    ----------
    design : Design
        True plant, nominal controller (its estimator, feed-forward switch and ``Ts``).
    choice : EstimatorChoice, optional
        The estimator (default the design's, with its options).
    n_phases : int
        Phases ``2 pi k/n_phases`` (one when neither plant nor model has a lattice).

    Returns
    -------
    tuple of LoopMargins
        One per phase; the worst margin is the minimum over them.
    """
    c = design.controller
    choice = estimator_choice(c.estimator, **c.estimator_params()) if choice is None else choice
    if design.plant.F_f2 == 0.0 and design.true_plant().F_f2 == 0.0:
        n_phases = 1
    theta = 2.0 * math.pi * np.arange(n_phases) / n_phases
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        maps, _ = frozen_maps(design, choice, FeedbackLaw(feedforward=c.feedforward), c.sample_period, theta)
    out = []
    for M in maps.M:
        # L(z) = -z^-1 G(z): the delay state is the held command, closing u = -L u gives M itself
        n = M.shape[0] - 1
        A = np.zeros((n + 1, n + 1))
        A[:n, :n], A[n, :n] = M[:n, :n], M[n, :n]
        B = np.concatenate([M[:n, n], [M[n, n]]])[:, None]
        C = np.zeros((1, n + 1))
        C[0, n] = -1.0
        out.append(loop_margins(A, B, C, 0.0))
    return tuple(out)


def margin_conditions(design: Design, *, choice: EstimatorChoice | None = None) -> tuple[Condition, ...]:
    """One condition per margin the design's ``[spec]`` requires: ``required < worst achieved``.

    Named ``sampled_gain_margin``, ``sampled_phase_margin``, ``sampled_disk_margin``; ``lhs`` the
    required margin, ``rhs`` the worst over 8 frozen lattice phases (so that the relation is ``<``
    and the ratio ``required/achieved`` is below 1 when it holds, like every other row).
    """
    limits = design.spec_or_default.margin_limits()
    if not limits:
        return ()
    per_phase = sampled_margins(design, choice=choice)
    out = []
    for name in MARGIN_NAMES:
        if name not in limits:
            continue
        need, unit = limits[name], MARGIN_UNITS[name]
        values = [m.value(name) for m in per_phase]
        worst = float(min(values))
        k = int(np.argmin(values))
        phase = f"worst at lattice phase {k}/{len(per_phase)} of a period" if len(per_phase) > 1 else \
            "no lattice"
        stable = all(m.stable for m in per_phase)
        shown = "" if unit == "1" else f" {unit}"
        out.append(Condition(
            name=f"sampled_{name}", passed=passes(need, worst, "<", 1.0), lhs=float(need), rhs=worst,
            unit=unit, ratio=need / worst if worst > 0 else math.inf,
            source="nanofb: docs/conditions.md#sampled-margins", relation="<", gain_dependent=True,
            description=(f"[spec] {name}_min {need:g}{shown} below the worst {name.replace('_', ' ')} "
                         f"{worst:.4g}{shown} of the sampled loop broken at the plant input ({phase}"
                         f"{'' if stable else '; the closed loop is unstable: margin 0'})")))
    return tuple(out)
