"""The force that drags the tip at ``v*`` over an uncompensated lattice: creep and inertial orbits.

Pushed with a constant force ``F`` (no feed-forward), the true plant
``m v' = F - F_f0 - F_f1 ln(v/v_1) - F_f2 sin(2 pi x/a)`` settles on an orbit
that repeats every lattice constant. Its mean velocity ``a/period(F)`` decides
which pushing force a tip needs to move at ``v*`` on average.

Quasi-static limit (``m -> 0``): ``v = v_1 exp((F - F_f0 - F_f2 sin(2 pi x/a))/F_f1)``
and the period is ``int_0^a dx/v``, so ``v_mean = v_1 exp((F - F_f0)/F_f1)/I_0(F_f2/F_f1)``
and ``F_creep = F_f0 + F_f1 ln(v*/v_1) + F_f1 ln I_0(F_f2/F_f1)``. This is also the force a
pinned tip (stuck before a maximum of the lattice force) needs before it moves.

With inertia a slip through a valley can carry the tip over the next maximum, and the
tip then lands on the creep manifold *past* it: it never has to creep over a maximum
and moves at ``v*`` with less force, ``F_slide <= F_creep``. :func:`constant_push_orbit`
integrates one orbit from the creep manifold just past a maximum; :func:`slide_force`
solves ``a/period(F) = v*`` for ``F_slide``. Where inertia is negligible the two forces
agree (``tests/test_paper_loop.py`` checks the closed form against the orbit).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import ive

from .._params import Design

__all__ = ["SlideForce", "slide_force", "creep_force", "constant_push_orbit"]

_TWO_PI = 2.0 * math.pi
#: Bound on ``ln v`` inside the right-hand sides (``exp(-2 ln v)`` must not overflow in trial steps).
_W_CLIP = 300.0
#: Start of the orbit: just past the maximum of the lattice force (phase 1/4), in lattice constants.
_START = 0.3


def creep_force(F_f0: float, F_f1: float, F_f2: float, v_1: float, v: float) -> float:
    """Quasi-static force ``F_f0 + F_f1 ln(v/v_1) + F_f1 ln I_0(F_f2/F_f1)`` [nN] for mean velocity ``v``."""
    z = F_f2 / F_f1
    return F_f0 + F_f1 * math.log(v / v_1) + F_f1 * (math.log(float(ive(0, z))) + z)


def _orbit_x(F, m, F0, F1, v1, A, a):
    """Orbit with the position as independent variable, state ``(ln v, t)`` (fast; may fail)."""
    b = _TWO_PI / a
    lv1 = math.log(v1)

    def rhs(x, y):
        w = min(max(y[0], -_W_CLIP), _W_CLIP)
        e = math.exp(-w)
        return [(F - F0 - F1 * (w - lv1) - A * math.sin(b * x)) / m * e * e, e]

    def jac(x, y):
        w = min(max(y[0], -_W_CLIP), _W_CLIP)
        e = math.exp(-w)
        r = (F - F0 - F1 * (w - lv1) - A * math.sin(b * x)) / m * e * e
        return [[-F1 / m * e * e - 2.0 * r, 0.0], [-e, 0.0]]

    x0 = _START * a
    w = (F - F0 - A * math.sin(b * x0)) / F1 + lv1  # on the creep manifold
    for k in range(2):  # the second period is measured: the manifold forgets the start
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # LSODA's own messages; failure is checked below
            sol = solve_ivp(rhs, (x0 + k * a, x0 + (k + 1) * a), [w, 0.0], method="LSODA", jac=jac,
                            rtol=1e-8, atol=[1e-8, 1e-300], first_step=1e-9 * a)
        if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
            raise ArithmeticError(f"lattice orbit at F = {F:g} nN: {sol.message}")
        w = float(sol.y[0, -1])
    return float(sol.y[1, -1]), math.exp(float(sol.y[0].max()))


def _orbit_t(F, m, F0, F1, v1, A, a, t_max):
    """Orbit in time, state ``(x, ln v)`` (Radau; robust, slower); ``inf`` beyond ``t_max``."""
    b = _TWO_PI / a
    lv1 = math.log(v1)

    def rhs(t, y):
        w = min(max(y[1], -_W_CLIP), _W_CLIP)
        v = math.exp(w)
        return [v, (F - F0 - F1 * (w - lv1) - A * math.sin(b * y[0])) / (m * v)]

    def jac(t, y):
        w = min(max(y[1], -_W_CLIP), _W_CLIP)
        v = math.exp(w)
        r = (F - F0 - F1 * (w - lv1) - A * math.sin(b * y[0])) / (m * v)
        return [[0.0, v], [-A * b * math.cos(b * y[0]) / (m * v), -F1 / (m * v) - r]]

    x0 = _START * a

    def one(t, y):
        return y[0] - (x0 + a)

    def two(t, y):
        return y[0] - (x0 + 2.0 * a)

    two.terminal = True
    w0 = (F - F0 - A * math.sin(b * x0)) / F1 + lv1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # overflow in rejected trial steps; success is checked below
        sol = solve_ivp(rhs, (0.0, t_max), [x0, w0], method="Radau", jac=jac, rtol=1e-8,
                        atol=[1e-10 * a, 1e-8], events=[one, two])
    if not sol.success:
        raise ArithmeticError(f"lattice orbit at F = {F:g} nN: {sol.message}")
    if len(sol.t_events[1]) == 0:
        return math.inf, math.exp(float(sol.y[1].max()))
    t1, t2 = float(sol.t_events[0][0]), float(sol.t_events[1][0])
    return t2 - t1, math.exp(float(sol.y[1][sol.t >= t1].max()))


def constant_push_orbit(F: float, *, m: float, F_f0: float, F_f1: float, v_1: float, F_f2: float, a: float,
                  t_max: float = math.inf) -> tuple[float, float]:
    """Period [s] and peak velocity [nm/s] of the plant's orbit under the constant push ``F`` [nN].

    The orbit starts on the creep manifold just past a maximum of the lattice force;
    the second lattice period is measured. ``t_max`` bounds the time-domain fallback
    (the period is ``inf`` when two periods take longer).
    """
    try:
        return _orbit_x(F, m, F_f0, F_f1, v_1, F_f2, a)
    except ArithmeticError:
        return _orbit_t(F, m, F_f0, F_f1, v_1, F_f2, a, t_max if math.isfinite(t_max) else 1e6)


@dataclass(frozen=True)
class SlideForce:
    """The forces that move the true plant at ``v*`` against its full lattice.

    Attributes
    ----------
    F_slide : float
        Constant push [nN] whose orbit has mean velocity ``v*`` (with inertia).
    F_creep : float
        Quasi-static value [nN], also the force a pinned tip needs to move.
    period : float
        Orbit period at ``F_slide`` [s] (``a/v*`` up to the root's tolerance).
    v_peak : float
        Peak velocity on that orbit [nm/s].
    branch : bool
        Whether an orbit with mean velocity ``v*`` exists (within 1 %). False: the mean
        velocity leaps over ``v*`` at ``F_slide`` (from creep slower than ``v*/200`` straight
        to sliding faster than ``v*``, for the paper's plant from ``F_f2 ~ 20 nN`` on), so no
        steady sliding at ``v*`` exists and the loop does something else.
    """

    F_slide: float
    F_creep: float
    period: float
    v_peak: float
    branch: bool


@lru_cache(maxsize=64)
def _slide(m, F0, F1, v1, A, a, vs) -> SlideForce:
    F_creep = creep_force(F0, F1, A, v1, vs)
    if A == 0.0:
        return SlideForce(F_creep, F_creep, a / vs, vs, True)

    def orbit(F):
        return constant_push_orbit(F, m=m, F_f0=F0, F_f1=F1, v_1=v1, F_f2=A, a=a, t_max=200.0 * a / vs)

    def h(F):
        tau = orbit(F)[0]
        return math.log(a / (tau * vs)) if math.isfinite(tau) else -math.inf

    # the mean velocity rises steeply with F: scan down from the creep force (an upper bound,
    # inertia only shortens the period) in steps of F_f1, so the bracket stays out of deep creep
    hi = F_creep + 0.01 * F1
    if h(hi) < 0:
        raise ArithmeticError(f"lattice orbit slower than v* at the creep force {F_creep:g} nN")
    lo = hi
    for _ in range(200):
        lo -= F1
        if h(lo) < 0:
            break
        hi = lo
    else:
        raise ArithmeticError("no pushing force below the creep force gives a mean velocity under v*")
    F = brentq(h, lo, hi, xtol=1e-6 * F1)
    tau, v_peak = orbit(F)
    # a root of a jump (the orbit's mean velocity leaps over v*) is no sliding orbit at v*
    return SlideForce(F, F_creep, tau, v_peak, bool(abs(math.log(tau * vs / a)) < 0.01))


def slide_force(design: Design) -> SlideForce:
    """:class:`SlideForce` of the design's true plant at its ``v*`` (cached)."""
    p = design.true_plant()
    return _slide(p.m, p.F_f0, p.F_f1, p.v_1, p.F_f2, p.a, design.motion.v_star)
