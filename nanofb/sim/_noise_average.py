"""The velocity of a tip whose friction the thermal noise blurs: the law it relaxes to, and its average.

When the velocity of the tip relaxes much faster than its position moves, it is at every
instant distributed as the stationary law of

    m dv = (F - F(v)) dt + sqrt(D_xi) dW

at the present external (spring plus lattice) force ``F``. That law is

    p(v | F) = exp(beta (F v - G(v))) / Z,    beta = 2 m / D_xi,   G' = F(v),

log-concave with its mode at the slaved velocity ``V(F)``. The position then follows the
averaged (homogenized) SDE ``dx = b(F) dt + sqrt(D_x(F)) dW`` with

* ``mu = E[v | F]`` and ``mu' = d mu/dF = beta Var(v | F)`` (``p`` is an exponential family in ``F``);
* ``D_x = 2 int_0^inf C_v(t) dt = 2 beta m int J(v)^2 / p(v) dv`` with
  ``J(v) = int_{-inf}^v (w - mu) p(w) dw`` (the cell problem of the velocity generator solved in
  closed form, 1-D);
* ``b = mu - K <(d Phi/dF) (v - mu)>``, where ``K = -dF/dx`` (spring plus lattice curvature) and
  ``Phi`` is the cell solution: the noise-induced drift, ``K * corr`` with
  ``corr = -beta^2 m int J (K_2 - J (v - mu)) / p dv``, ``K_2(v) = int_{-inf}^v ((w - mu)^2 - Var) p``.

In the weak-noise limit these are ``V + D_xi |F''|/(4 m F'^2)``, ``1/F'``, ``D_xi/F'^2`` and
``corr = D_xi F''/(4 F'^4)``: half the noise-induced drift of the friction *linearized* at ``V``
(Hottovy et al.), the skew of ``p`` taking the other half (checked against finite differences of
the cell solution). For Coulomb friction ``F_c sign(v)`` they are ``D F/(m (F_c^2 - F^2))``,
``D/(m F_c^2)`` and ``(5/4) D^3/(m^2 F_c^4)`` at ``F = 0``. Both limits are tested
(``tests/test_sim_step_choice.py``).

Only the ``smooth`` law is averaged (the ``paper`` law stops a path at ``v <= 0``, the ``linear``
law is linear). The integrals use the trapezoid rule with Euler-Maclaurin corrections on a grid
that is split at ``v = 0`` (where friction changes sign within ``v_r``) and graded towards it, over
the range where ``p`` exceeds ``exp(-DROP)`` of its maximum.

References
----------
G. A. Pavliotis, A. M. Stuart, *Multiscale Methods: Averaging and Homogenization*, Springer
(2008), ch. 11 (homogenization of SDEs: effective drift and diffusion from the cell problem).
S. Hottovy, A. McDaniel, G. Volpe, J. Wehr, Commun. Math. Phys. 336 (2015) (noise-induced drift).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["velocity_law", "velocity_moments", "N_AVG", "DROP"]

#: Grid intervals per side of ``v = 0`` (the kernel's resolution; tests check it against a fine grid).
N_AVG = 48
#: The grid covers ``beta (F v - G(v)) >= max - DROP``.
DROP = 27.0
#: Grading exponent of the grid towards ``v = 0``: nodes at ``v_end t^GRADE`` for uniform ``t``.
GRADE = 2.0


@njit(cache=True, error_model="numpy")
def _fG(v, F0, F1, v1, vr):
    """Smooth-law friction ``F(v)`` and its antiderivative ``G(v)`` (``G(0) = -F_f1 v_r``)."""
    av = abs(v)
    if av > vr:
        t = vr / av
        t2 = t * t
        if t2 < 1e-8:  # ln((1 + sqrt(1 + t^2))/2) and sqrt(1 + t^2) to O(t^4)
            corr = t2 * (0.25 - 0.09375 * t2)
            r = 1.0 + 0.5 * t2
        else:
            r = math.sqrt(1.0 + t2)
            corr = math.log(0.5 * (1.0 + r))
        mag = F0 + F1 * (math.log(av / v1) + corr)
        hyp = av * r
    else:
        mag = F1 * math.asinh(av / vr) if vr > 0.0 else 0.0
        hyp = math.sqrt(v * v + vr * vr)
    return (mag if v >= 0.0 else -mag), av * mag - F1 * hyp


@njit(cache=True, error_model="numpy")
def _edge(F, beta, vs, Emax, side, F0, F1, v1, vr, scale):
    """Where ``E(v) = Emax - DROP`` on ``side`` (+1 right of the mode ``vs``, -1 left): Newton, concave E."""
    v = vs + side * scale
    for _ in range(60):
        f, G = _fG(v, F0, F1, v1, vr)
        g = beta * (F * v - G) - Emax + DROP
        d = beta * (F - f)
        if d == 0.0 or not math.isfinite(g):
            break
        vn = v - g / d
        if side * (vn - vs) <= 0.0:  # stay on our side of the mode
            vn = vs + 0.5 * (v - vs)
        if abs(vn - v) <= 1e-10 * (abs(v) + scale):
            v = vn
            break
        v = vn
    return v


@njit(cache=True, error_model="numpy")
def _node(i, n, lo, hi, split):
    """Node ``i`` of the grid: ``v(s)``, ``dv/ds``, ``d^2v/ds^2`` at ``s = (i - n)/n``.

    Split at 0 when ``lo < 0 < hi``: ``v = L s |s|`` with ``L = |lo|`` (s < 0) or ``hi``
    (s > 0), graded towards ``v = 0``; otherwise linear in ``s``.
    """
    s = (i - n) / n
    if split:
        if i == n:
            return 0.0, 0.0, 0.0
        L = -lo if i < n else hi
        return L * s * abs(s), 2.0 * L * abs(s), (2.0 * L if s > 0 else -2.0 * L)
    return lo + 0.5 * (hi - lo) * (s + 1.0), 0.5 * (hi - lo), 0.0


@njit(cache=True, error_model="numpy")
def _em(a0, d0, aN, dN, vp0, vpp0, vpN, vppN, akink, Lm, Lp, split, c):
    """Euler-Maclaurin end (and kink) correction of a trapezoid sum in ``s``.

    ``a, d`` are the integrand ``a(v)`` and ``a'(v)`` at the first and last node; at the kink
    ``v = 0`` (``dv/ds = 0``) the one-sided slopes of ``g = a dv/ds`` are ``-/+ 2 L a(0)``.
    """
    out = -c * ((dN * vpN * vpN + aN * vppN) - (d0 * vp0 * vp0 + a0 * vpp0))
    if split:
        out -= c * (-2.0 * Lm * akink - 2.0 * Lp * akink)
    return out


@njit(cache=True, error_model="numpy")
def _running_integrals(v, vp, vpp, p, Ep, mu, var, n, h, c, split, Lm, Lp):
    """Running integrals ``J(v) = int_{-inf}^v psi p`` and ``K2(v) = int_{-inf}^v (psi^2 - var) p``.

    Each from the nearer end (no cancellation in the tails), with the node-wise Euler-Maclaurin
    correction; ``p`` normalized, on the grid of :func:`velocity_moments` (``2 n + 1`` nodes).
    """
    N = 2 * n + 1
    J, K2 = np.empty(N), np.empty(N)
    gJ = gK = dJ0 = dK0 = 0.0
    for i in range(N):
        ps = v[i] - mu
        aj, ak2 = ps * p[i], (ps * ps - var) * p[i]
        dj = p[i] * (1.0 + ps * Ep[i]) * vp[i] * vp[i] + aj * vpp[i]
        dk = p[i] * (2.0 * ps + (ps * ps - var) * Ep[i]) * vp[i] * vp[i] + ak2 * vpp[i]
        if i == 0:
            dJ0, dK0 = dj, dk
            J[0], K2[0] = 0.0, 0.0
        else:
            gJ += 0.5 * h * (aj * vp[i] + (v[i - 1] - mu) * p[i - 1] * vp[i - 1])
            gK += 0.5 * h * (ak2 * vp[i] + ((v[i - 1] - mu) ** 2 - var) * p[i - 1] * vp[i - 1])
            kj = kk = 0.0
            if split and i == n:  # the slope of g from the left at the kink
                dj, dk = -2.0 * Lm * aj, -2.0 * Lm * ak2
            elif split and i > n:
                kj = -2.0 * (Lm + Lp) * (-mu * p[n])
                kk = -2.0 * (Lm + Lp) * ((mu * mu - var) * p[n])
            J[i] = gJ - c * (dj - dJ0 + kj)
            K2[i] = gK - c * (dk - dK0 + kk)
    gJ = gK = dJN = dKN = 0.0
    for i in range(N - 1, -1, -1):
        if v[i] < mu:
            break
        ps = v[i] - mu
        aj, ak2 = ps * p[i], (ps * ps - var) * p[i]
        dj = p[i] * (1.0 + ps * Ep[i]) * vp[i] * vp[i] + aj * vpp[i]
        dk = p[i] * (2.0 * ps + (ps * ps - var) * Ep[i]) * vp[i] * vp[i] + ak2 * vpp[i]
        if i == N - 1:
            dJN, dKN = dj, dk
            J[i], K2[i] = 0.0, 0.0
            continue
        gJ += 0.5 * h * (aj * vp[i] + (v[i + 1] - mu) * p[i + 1] * vp[i + 1])
        gK += 0.5 * h * (ak2 * vp[i] + ((v[i + 1] - mu) ** 2 - var) * p[i + 1] * vp[i + 1])
        kj = kk = 0.0
        if split and i == n:  # the slope of g from the right at the kink
            dj, dk = 2.0 * Lp * aj, 2.0 * Lp * ak2
        elif split and i < n:
            kj = -2.0 * (Lm + Lp) * (-mu * p[n])
            kk = -2.0 * (Lm + Lp) * ((mu * mu - var) * p[n])
        # -int_v^end = -(trapezoid - c (g'(end) - g'(v) [+ kink]))
        J[i] = -(gJ - c * (dJN - dj + kj))
        K2[i] = -(gK - c * (dKN - dk + kk))
    return J, K2


@njit(cache=True, error_model="numpy")
def velocity_moments(F, beta, m, F0, F1, v1, vr, n):
    """Moments of ``p(v | F)`` for the smooth law: ``(mu, var, D_x, corr)``.

    ``mu = E[v|F]``, ``var = Var(v|F)`` (so ``d mu/dF = beta var``), ``D_x`` the
    variance rate of the averaged position and ``corr`` the noise-induced drift per
    unit ``K`` (module docstring). ``vr`` is the smooth law's ``v_r`` (0 when it
    underflows), ``n`` the intervals per side of ``v = 0``. The trapezoid rule in the
    grid variable ``s`` with Euler-Maclaurin corrections at the ends, at the kink and, for
    the running integrals, at every node: fourth order (``tests/test_sim_step_choice.py``).
    """
    e = abs(F) / F1
    if vr > 0.0 and e < 1.0:
        vs = vr * math.sinh(F / F1)
    else:
        mag = v1 * math.exp(min((abs(F) - F0) / F1, 690.0)) * (1.0 - math.exp(-2.0 * e))
        vs = mag if F > 0 else -mag
    fs, Gs = _fG(vs, F0, F1, v1, vr)
    Emax = beta * (F * vs - Gs)
    cs = F1 / math.sqrt(vs * vs + vr * vr)
    scale = max(math.sqrt(2.0 * DROP / (beta * cs)), DROP / (beta * (abs(F) + F1)))
    lo = _edge(F, beta, vs, Emax, -1.0, F0, F1, v1, vr, scale)
    hi = _edge(F, beta, vs, Emax, 1.0, F0, F1, v1, vr, scale)
    split = lo < 0.0 < hi
    Lm, Lp = -lo, hi
    N = 2 * n + 1
    h = 1.0 / n
    c = h * h / 12.0
    v, vp, vpp = np.empty(N), np.empty(N), np.empty(N)
    p, Ep = np.empty(N), np.empty(N)
    z0 = z1 = z2 = 0.0
    for i in range(N):
        v[i], vp[i], vpp[i] = _node(i, n, lo, hi, split)
        f, G = _fG(v[i], F0, F1, v1, vr)
        p[i] = math.exp(beta * (F * v[i] - G) - Emax)
        Ep[i] = beta * (F - f)
        w = h * vp[i] * (0.5 if (i == 0 or i == N - 1) else 1.0)
        z0 += w * p[i]
        z1 += w * p[i] * v[i]
        z2 += w * p[i] * v[i] * v[i]
    ak = p[n] if split else 0.0
    a, b = p[0], p[N - 1]
    z0 += _em(a, a * Ep[0], b, b * Ep[N - 1], vp[0], vpp[0], vp[N - 1], vpp[N - 1], ak, Lm, Lp, split, c)
    z1 += _em(a * v[0], a * (1.0 + v[0] * Ep[0]), b * v[N - 1], b * (1.0 + v[N - 1] * Ep[N - 1]),
              vp[0], vpp[0], vp[N - 1], vpp[N - 1], 0.0, Lm, Lp, split, c)
    z2 += _em(a * v[0] ** 2, a * v[0] * (2.0 + v[0] * Ep[0]), b * v[N - 1] ** 2,
              b * v[N - 1] * (2.0 + v[N - 1] * Ep[N - 1]), vp[0], vpp[0], vp[N - 1], vpp[N - 1], 0.0,
              Lm, Lp, split, c)
    mu = z1 / z0
    var = max(z2 / z0 - mu * mu, 0.0)
    for i in range(N):
        p[i] /= z0
    J, K2 = _running_integrals(v, vp, vpp, p, Ep, mu, var, n, h, c, split, Lm, Lp)
    sD = sC = 0.0
    for i in range(N):
        w = h * vp[i] * (0.5 if (i == 0 or i == N - 1) else 1.0)
        q = J[i] / p[i]
        sD += w * J[i] * q
        sC += w * q * (K2[i] - J[i] * (v[i] - mu))
    # end corrections (the kink: J^2/p and J (K2 - J psi)/p at v = 0)
    q0, qN = J[0] / p[0], J[N - 1] / p[N - 1]
    ps0, psN = v[0] - mu, v[N - 1] - mu
    a0, aN = J[0] * q0, J[N - 1] * qN
    sD += _em(a0, 2.0 * J[0] * ps0 - a0 * Ep[0], aN, 2.0 * J[N - 1] * psN - aN * Ep[N - 1],
              vp[0], vpp[0], vp[N - 1], vpp[N - 1], J[n] * J[n] / p[n] if split else 0.0, Lm, Lp, split, c)
    b0, bN = q0 * (K2[0] - J[0] * ps0), qN * (K2[N - 1] - J[N - 1] * psN)
    db0 = ps0 * (K2[0] - J[0] * ps0) - J[0] * var - J[0] * q0 - b0 * Ep[0]
    dbN = psN * (K2[N - 1] - J[N - 1] * psN) - J[N - 1] * var - J[N - 1] * qN - bN * Ep[N - 1]
    bk = (J[n] / p[n]) * (K2[n] + J[n] * mu) if split else 0.0
    sC += _em(b0, db0, bN, dbN, vp[0], vpp[0], vp[N - 1], vpp[N - 1], bk, Lm, Lp, split, c)
    return mu, var, 2.0 * beta * m * sD, -beta * beta * m * sC


def velocity_law(F: float, *, D_xi: float, m: float, F_f0: float, F_f1: float, v_1: float,
                 n: int = N_AVG) -> dict[str, float]:
    """The averaged tip at external force ``F`` [nN] (smooth friction law): a dict of floats.

    Keys: ``mu`` (mean velocity, nm/s), ``var`` ((nm/s)^2), ``mobility`` (``d mu/dF``,
    nm/(s nN)), ``D_x`` (nm^2/s), ``corr`` (noise-induced drift per unit of curvature
    ``K``, nm^2/(s nN)), ``tau_v`` (integrated velocity correlation time ``D_x/(2 var)``, s).
    """
    if not (D_xi > 0 and m > 0 and F_f1 > 0 and v_1 > 0 and n >= 4):
        raise ValueError("velocity_law needs D_xi, m, F_f1, v_1 > 0 and n >= 4")
    log_vr = math.log(2.0 * v_1) - F_f0 / F_f1
    if log_vr > 709.0:  # math.exp would raise OverflowError (F_f0 = -800 nN, F_f1 = 1 nN)
        raise ValueError(f"velocity_law: v_r = 2 v_1 exp(-F_f0/F_f1) overflows (F_f0/F_f1 = "
                         f"{F_f0 / F_f1:.4g}): the mean friction is negative at every representable velocity")
    vr = math.exp(log_vr)
    beta = 2.0 * m / D_xi
    mu, var, Dx, corr = velocity_moments(float(F), beta, m, F_f0, F_f1, v_1, vr, int(n))
    return {"mu": mu, "var": var, "mobility": beta * var, "D_x": Dx, "corr": corr,
            "tau_v": Dx / (2.0 * var) if var > 0 else 0.0}
