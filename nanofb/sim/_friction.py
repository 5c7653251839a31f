"""Friction laws of the plant: the paper's, a smooth odd regularization, the linearized one.

Every law gives the mean friction force ``F(v)`` [nN] (positive opposes
positive velocity), its slope ``F'(v)`` and curvature ``F''(v)``, and the
inverse ``V(F)`` (the velocity at which friction equals a force, used for the
slaved velocity of stiff steps and for the overdamped model).

``paper``
    ``F = F_f0 + F_f1 ln(v/v_1)``, defined for ``v > 0`` only. A path that
    needs ``v <= 0`` is stopped and flagged (reason ``v<=0``). Note that as
    ``v -> 0+`` the law makes friction *push forward* without bound, so a
    deterministic path never reaches ``v = 0``; only noise or a numerical
    overshoot does.
``smooth`` (default)
    ``F = F_f1 asinh(v / v_r)``, ``v_r = 2 v_1 exp(-F_f0/F_f1)``: the
    rate-and-state regularization of Rice & Ben-Zion (1996) and Lapusta et al.
    (2000), the form a thermally activated (Eyring) process gives. It is odd,
    smooth and strictly increasing, and for ``v > 0``
    ``0 <= F_smooth - F_paper = F_f1 ln((1 + sqrt(1 + t^2))/2) <= F_f1 t^2/4``
    with ``t = v_r/v``. For the paper's parameters (``v_r = 9.1e-5 nm/s``)
    the difference is below ``1e-6 F_f1`` for ``v >= 0.05 nm/s`` and below
    ``2.3e-10 nN`` at ``v = v* = 3 nm/s``: see :func:`smooth_tolerance`.
``linear``
    ``F = F_f0 + F_f1 ln(v*/v_1) + (F_f1/v*) (v - v*)``: the paper's law
    linearized at the desired velocity ``v*``, for exact validation against
    linear theory.

References
----------
J. R. Rice, Y. Ben-Zion, "Slip complexity in earthquake fault models",
PNAS 93 (1996). N. Lapusta, J. R. Rice, Y. Ben-Zion, G. Zheng, "Elastodynamic
analysis for slow tectonic loading ...", J. Geophys. Res. 105 (2000).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import njit

__all__ = ["FrictionLaw", "FRICTION_LAWS", "friction_force", "smooth_tolerance", "fric_path_mean",
           "bridge_mean_log_coulomb", "phi_sign_log"]

PAPER, SMOOTH, LINEAR = 0, 1, 2


@dataclass(frozen=True)
class FrictionLaw:
    """A selectable friction law (the kernel dispatches on ``code``)."""

    name: str
    code: int
    description: str
    defined_for_negative_v: bool

    def __post_init__(self) -> None:
        if self.code not in (PAPER, SMOOTH, LINEAR):
            raise ValueError(f"friction law {self.name!r}: unknown kernel code {self.code}")


FRICTION_LAWS: dict[str, FrictionLaw] = {
    "paper": FrictionLaw("paper", PAPER, "F_f0 + F_f1 ln(v/v_1), v > 0 only (stop and flag v <= 0)", False),
    "smooth": FrictionLaw("smooth", SMOOTH, "F_f1 asinh(v/v_r), v_r = 2 v_1 exp(-F_f0/F_f1) (odd)", True),
    "linear": FrictionLaw("linear", LINEAR, "paper law linearized at v*", True),
}


@njit(cache=True, error_model="numpy")
def fric(code, v, F0, F1, v1, vs):
    """Friction force, slope and curvature ``(F, F', F'')`` at velocity ``v``.

    For ``code == PAPER`` the caller guarantees ``v > 0``.
    """
    if code == SMOOTH:
        return fric_vr(code, v, F0, F1, v1, vs, smooth_vr(F0, F1, v1))
    return fric_vr(code, v, F0, F1, v1, vs, 0.0)


@njit(cache=True, error_model="numpy")
def smooth_vr(F0, F1, v1):
    """``v_r = 2 v_1 exp(-F_f0/F_f1)`` of the smooth law as :func:`fric` evaluates it."""
    return math.exp(math.log(2.0 * v1) - F0 / F1)  # 0 when it underflows


@njit(cache=True, error_model="numpy")
def path_mean_vr(v1, r0):
    """``v_r`` as :func:`fric_path_mean` evaluates it (``r0 = F_f0/F_f1``)."""
    return 2.0 * v1 * math.exp(-r0)


@njit(cache=True, error_model="numpy")
def fric_vr(code, v, F0, F1, v1, vs, vr):
    """:func:`fric` with ``vr = smooth_vr(F0, F1, v1)`` precomputed (the kernel's form; smooth law only)."""
    if code == PAPER:
        iv = 1.0 / v
        return F0 + F1 * math.log(v / v1), F1 * iv, -F1 * iv * iv
    if code == SMOOTH:
        # vr is 0 when it underflows: then only the first branch is taken
        av = abs(v)
        if av > vr:
            iav = 1.0 / av  # one division; the slopes multiply by it (issue 10 C)
            t = vr * iav
            t2 = t * t
            if t2 < 1e-8:
                corr = t2 * (0.25 - 0.09375 * t2)  # ln((1 + sqrt(1 + t^2))/2)
                ir = 1.0 - 0.5 * t2
            else:
                r = math.sqrt(1.0 + t2)
                corr = math.log(0.5 * (1.0 + r))
                ir = 1.0 / r
            mag = F0 + F1 * (math.log(av / v1) + corr)
            d1 = F1 * iav * ir
            d2 = -d1 * ir * ir * iav
            return (mag if v > 0 else -mag), d1, (d2 if v > 0 else -d2)
        z = v / vr
        r = math.sqrt(1.0 + z * z)
        return F1 * math.asinh(z), F1 / (vr * r), -F1 * z / (vr * vr * r * r * r)
    # LINEAR
    return F0 + F1 * math.log(vs / v1) + F1 / vs * (v - vs), F1 / vs, 0.0


@njit(cache=True, error_model="numpy")
def fric_path_mean(code, v, w, Fv, Fw, cv, c2v, F1, v1, r0):
    """Mean of the friction force along the straight path from ``v`` to ``w``.

    ``(G(w) - G(v))/(w - v)`` with the antiderivative ``G`` in closed form
    (``v F(v) - F_f1 sqrt(v^2 + v_r^2)`` for ``smooth``, ``v F(v) - F_f1 v``
    for ``paper``); its Taylor expansion at ``v`` to second order in ``w - v``
    when ``|w - v|`` is below ``1e-3 |v|`` (cancellation). ``Fv, Fw, cv, c2v`` are
    ``F(v), F(w), F'(v), F''(v)``, and ``F0/F1`` is passed as ``r0`` for
    ``v_r = 2 v_1 exp(-F_f0/F_f1)``.
    """
    return fric_path_mean_vr(code, v, w, Fv, Fw, cv, c2v, F1, path_mean_vr(v1, r0) if code == SMOOTH else 0.0)


@njit(cache=True, error_model="numpy")
def fric_path_mean_vr(code, v, w, Fv, Fw, cv, c2v, F1, vr):
    """:func:`fric_path_mean` with ``vr = path_mean_vr(v1, r0)`` precomputed (unused unless smooth).

    ``hypot(w, vr)`` is ``|w|`` to the last bit when ``vr < 1e-9 |w|``
    (relative correction below ``5e-19``), which skips the call in that case.
    """
    d = w - v
    if code == LINEAR:
        return 0.5 * (Fv + Fw)
    if abs(d) <= 1e-3 * abs(v):
        return Fv + 0.5 * cv * d + c2v * d * d / 6.0
    if code == PAPER:
        return (w * Fw - v * Fv) / d - F1
    aw, av = abs(w), abs(v)
    hw = aw if vr < 1e-9 * aw else math.hypot(w, vr)
    hv = av if vr < 1e-9 * av else math.hypot(v, vr)
    # (hw - hv)/d == (w + v)/(hw + hv) since hw^2 - hv^2 = w^2 - v^2: no cancellation for |v|, |w| << vr
    return (w * Fw - v * Fv) / d - F1 * (w + v) / (hw + hv)


_PHI_STEP = 1.0 / 128.0
_PHI_RMAX = 12.0


def _phi_table() -> np.ndarray:
    """``phi(r) = E[sign(r + Z) ln|r + Z|]``, ``Z ~ N(0, 1)``, on ``r = 0, 1/128, ..., 12``.

    ``phi(r) = int_0^inf ln(y) (n(y - r) - n(y + r)) dy`` (``n``: the normal
    density); the integrand vanishes like ``y ln y`` at 0, so the trapezoid
    rule on a fine grid is accurate (checked against adaptive quadrature in
    the tests).
    """
    r = np.arange(int(round(_PHI_RMAX / _PHI_STEP)) + 1)[:, None] * _PHI_STEP
    y = np.linspace(0.0, _PHI_RMAX + 10.0, 8001)[None, 1:]
    c = 1.0 / math.sqrt(2.0 * math.pi)
    f = np.log(y) * c * (np.exp(-0.5 * (y - r) ** 2) - np.exp(-0.5 * (y + r) ** 2))
    dy = y[0, 1] - y[0, 0]
    return (f.sum(axis=1) - 0.5 * f[:, -1]) * dy


_PHI = _phi_table()


@njit(cache=True, error_model="numpy")
def phi_sign_log(r):
    """``E[sign(r + Z) ln|r + Z|]`` (odd in ``r``): table, asymptotic series beyond ``r = 12``."""
    a = abs(r)
    if a >= _PHI_RMAX:
        q = 1.0 / (a * a)
        val = math.log(a) - q * (0.5 + 0.75 * q)
    else:
        u = a / _PHI_STEP
        i = int(u)
        f = u - i
        val = _PHI[i] + f * (_PHI[i + 1] - _PHI[i])
    return val if r >= 0.0 else -val


_BR_X = np.array([0.0337652428984240, 0.1693953067668677, 0.3806904069584015,
                  0.6193095930415985, 0.8306046932331323, 0.9662347571015760])
_BR_W = np.array([0.0856622461895852, 0.1803807865240693, 0.2339569672863455,
                  0.2339569672863455, 0.1803807865240693, 0.0856622461895852])
_BR_SD = np.sqrt(_BR_X * (1.0 - _BR_X))
_BR_LOGSD = np.log(_BR_SD)


@njit(cache=True, error_model="numpy")
def bridge_mean_log_coulomb(v, w, S, F0, F1, v1):
    """Mean of ``sign(B)(F_f0 + F_f1 ln(|B|/v_1))`` over a Brownian bridge ``B`` from ``v`` to ``w``.

    ``B(theta) ~ N(v + theta (w - v), S^2 theta (1 - theta))``, ``theta`` in
    ``[0, 1]`` (6-point Gauss-Legendre rule); per node the Gaussian mean is
    ``(F_f0 - F_f1 ln v_1 + F_f1 ln s) erf(r/sqrt 2) + F_f1 phi(r)``, ``r = mu/s``.
    """
    acc = 0.0
    d = w - v
    A = F0 + F1 * (math.log(S) - math.log(v1))
    for i in range(6):
        r = (v + _BR_X[i] * d) / (S * _BR_SD[i])
        acc += _BR_W[i] * ((A + F1 * _BR_LOGSD[i]) * math.erf(r * 0.7071067811865476) + F1 * phi_sign_log(r))
    return acc


@njit(cache=True, error_model="numpy")
def fric_inv(code, F, F0, F1, v1, vs):
    """Velocity at which the friction force equals ``F`` (huge values are capped at 1e300)."""
    if code == PAPER:
        e = (F - F0) / F1
        return v1 * math.exp(min(e, 690.0))
    if code == SMOOTH:
        e = abs(F) / F1
        if e < 1.0:
            vr = math.exp(math.log(2.0 * v1) - F0 / F1)
            return vr * math.sinh(F / F1)
        # v_r sinh(e) = v_1 exp((|F| - F_f0)/F_f1) (1 - exp(-2e)), overflow-free
        mag = v1 * math.exp(min((abs(F) - F0) / F1, 690.0)) * (1.0 - math.exp(-2.0 * e))
        return mag if F > 0 else -mag
    return vs + (F - F0 - F1 * math.log(vs / v1)) * vs / F1


@njit(cache=True, error_model="numpy")
def _force_array(code, v, F0, F1, v1, vs):
    out = np.empty((3, v.shape[0]))
    for i in range(v.shape[0]):
        out[0, i], out[1, i], out[2, i] = fric(code, v[i], F0, F1, v1, vs)
    return out


def friction_force(name: str, v, *, F_f0: float, F_f1: float, v_1: float, v_star: float) -> np.ndarray:
    """Evaluate a friction law (vectorized, for inspection and tests).

    Parameters
    ----------
    name : str
        A key of :data:`FRICTION_LAWS`.
    v : array_like
        Velocities [nm/s] (> 0 for ``paper``).
    F_f0, F_f1 : float
        Friction parameters [nN].
    v_1, v_star : float
        Reference and desired velocity [nm/s].

    Returns
    -------
    numpy.ndarray
        Array of shape ``(3,) + v.shape``: ``F``, ``dF/dv``, ``d2F/dv2``.
    """
    law = FRICTION_LAWS[name]
    v = np.asarray(v, dtype=float)
    if law.code == PAPER and np.any(v <= 0):
        raise ValueError("the paper's friction law is defined for v > 0 only")
    out = _force_array(law.code, v.ravel(), float(F_f0), float(F_f1), float(v_1), float(v_star))
    return out.reshape((3,) + v.shape)


def smooth_tolerance(v_min: float, *, F_f0: float, F_f1: float, v_1: float) -> float:
    """Bound on ``|F_smooth - F_paper|`` [nN] for all ``v >= v_min``.

    The bound is ``F_f1 t^2/4`` with ``t = 2 v_1 exp(-F_f0/F_f1) / v_min``.
    """
    t = 2.0 * v_1 * math.exp(-F_f0 / F_f1) / v_min
    return F_f1 * t * t / 4.0
