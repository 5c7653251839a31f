"""Exact one-step coefficients of the damped linear oscillator driven by white noise.

Over a step of length ``h`` the locally linearized plant is

    d(xi, w) = A (xi, w) dt + b dt + (0, sigma/m) dW,   A = [[0, 1], [-K/m, -c/m]],

with ``xi = x - x_n``, ``w = v - v_n``, constant ``b``. Starting from zero its
solution is ``z(h) = h phi1(hA) b + I`` with the Gaussian stochastic integral
``I = int_0^h exp(A (h - t)) (0, sigma/m) dW(t)``. This module returns, for
``M = hA`` with trace ``2s`` and determinant ``det``:

* ``alpha, beta``: ``phi1(M) = alpha I + beta (M - s I)``;
* ``w``: the divided difference ``e[mu1, mu2]`` (``exp(M) = u I + w (M - sI)``);
* ``Jxx = int_0^1 (g_x/h)^2``, ``Jvv = int_0^1 g_v^2`` with
  ``g(theta) = exp(theta M) e_2``; also ``int g_x g_v = h w^2 / 2`` exactly.

The formulas must hold from ``|M| << 1`` (resolved ringing) to
``h c/m ~ 1e14`` (the friction slope of the smooth law at ``v = 0``), for
complex, real, nearly equal and positive eigenvalues (negative ``K`` on the
rising flank of the lattice force). Three branches:

* eigenvalues well separated relative to ``max(1, |s|)``: divided differences
  of the scalar ``phi1`` (real or complex argument), stable because the
  denominators are not small;
* nearly equal eigenvalues: ``exp(theta M) = e^{theta s}(C I + theta S (M - sI))``
  with ``(M - sI)^2 = d^2 I`` and ``C, S`` even series in ``theta^2 d^2``,
  integrated term by term against ``I_k(t) = int_0^1 theta^k e^{theta t}``,
  which are computed by a positive series and backward recursion
  (``|t| <= 40``) or by forward recursion (``|t| > 40``), both stable.

References
----------
N. J. Higham, *Functions of Matrices*, SIAM 2008 (divided differences,
Sec. 4.6 and 10.4). M. Hochbruck, A. Ostermann, "Exponential integrators",
Acta Numerica 19 (2010). C. F. Van Loan, "Computing integrals involving the
matrix exponential", IEEE TAC 23 (1978) (used by the tests, not here).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["ou2_coeffs", "ou2_coeffs_im", "phi1_real", "phi1_complex", "ik_table", "MU_MAX", "WORK_LEN"]

#: Largest real eigenvalue of ``hA`` accepted (growth e^30 in one step).
MU_MAX = 30.0
_TAU2 = 1e-6  # squared relative half-separation below which series are used
_NT = 14  # series terms
_KM = 2 * _NT  # highest I_k needed
#: Length of each row of the scratch array of :func:`ou2_coeffs`.
WORK_LEN = _KM + 1
_INV = np.array([0.0] + [1.0 / k for k in range(1, 2 * _KM + 410)])
_INVFACT = np.array([1.0 / math.factorial(k) for k in range(2 * _KM + 4)])
_S2 = np.array([2.0 ** (2 * n + 1) / math.factorial(2 * n + 2) for n in range(_NT)])
_C2 = np.array([1.0] + [2.0 ** (2 * n - 1) / math.factorial(2 * n) for n in range(1, _NT)])
_CS = np.array([4.0**n / math.factorial(2 * n + 1) for n in range(_NT)])


@njit(cache=True, error_model="numpy")
def phi1_real(z):
    """``(e^z - 1)/z`` for real ``z`` (``1`` at ``z = 0``)."""
    if z == 0.0:
        return 1.0
    return math.expm1(z) / z


@njit(cache=True, error_model="numpy")
def phi1_complex(x, y):
    """Real and imaginary parts of ``(e^z - 1)/z`` at ``z = x + iy``."""
    r2 = x * x + y * y
    if r2 < 0.01:
        # Taylor: sum z^n/(n+1)!, 12 terms (error < 1e-17 for |z| < 0.1)
        sr, si = 0.0, 0.0
        for n in range(11, -1, -1):
            # Horner: s = 1/(n+1)! + z s
            nr = x * sr - y * si
            ni = x * si + y * sr
            sr = _INVFACT[n + 1] + nr
            si = ni
        return sr, si
    a = math.expm1(x) * math.cos(y) - 2.0 * math.sin(0.5 * y) ** 2  # Re(e^z - 1)
    b = math.exp(x) * math.sin(y)  # Im(e^z - 1)
    return (a * x + b * y) / r2, (b * x - a * y) / r2


@njit(cache=True, error_model="numpy")
def ik_table(t, km, out):
    """Fill ``out[k] = int_0^1 theta^k exp(theta t) dtheta`` for ``k <= km``, ``t <= 0``."""
    if t == 0.0:
        for k in range(km + 1):
            out[k] = 1.0 / (k + 1)
        return
    if -t <= 0.5:
        # direct series I_k = sum_n t^n / (n! (n + k + 1)), as many terms as |t| needs
        nn = 1
        c = 1.0
        while nn < 24:
            c *= t * _INV[nn]
            nn += 1
            if abs(c) < 1e-18:
                break
        for k in range(km + 1):
            c = 1.0
            acc = _INV[k + 1]
            for n in range(1, nn):
                c *= t * _INV[n]
                acc += c * _INV[n + k + 1]
            out[k] = acc
        return
    et = math.exp(t)
    if -t > 40.0:
        out[0] = math.expm1(t) / t
        for k in range(1, km + 1):
            out[k] = (et - k * out[k - 1]) / t
        return
    # top value by the positive series e^t sum_n (-t)^n km!/(km+n+1)!
    term = _INV[km + 1]
    acc = term
    mt = -t
    for n in range(km + 2, km + 400):
        term *= mt * _INV[n]
        acc += term
        if term < 1e-18 * acc:
            break
    out[km] = et * acc
    for k in range(km, 0, -1):
        out[k - 1] = (et - t * out[k]) * _INV[k]


@njit(cache=True, error_model="numpy")
def _sinhc_cosh(d2):
    """``(sinh(d)/d, cosh(d))`` as functions of ``d^2`` (any sign), for ``|d^2| <= 1``."""
    s, c = 0.0, 0.0
    for j in range(11, -1, -1):
        s = _INVFACT[2 * j + 1] + d2 * s
        c = _INVFACT[2 * j] + d2 * c
    return s, c


@njit(cache=True, error_model="numpy")
def ou2_coeffs(h, K, c, m):
    """Coefficients ``(alpha, beta, w, Jxx, Jvv, mu_max)`` of a step (see module doc).

    ``c >= 0`` is the friction slope, ``K`` the stiffness (any sign), ``m > 0``.
    ``mu_max`` is the largest real part of an eigenvalue of ``hA``; when it
    exceeds :data:`MU_MAX` the other values are not computed (zeros).

    No scratch argument: an array argument costs two atomic reference-count
    updates per call, so the rare nearly-equal-eigenvalue branch allocates its
    own scratch space.
    """
    return ou2_coeffs_im(h, K, c, 1.0 / m)


@njit(cache=True, error_model="numpy")
def ou2_coeffs_im(h, K, c, im):
    """:func:`ou2_coeffs` with ``im = 1/m`` (the kernel's form: it multiplies, never divides by ``m``)."""
    al, be, w, jxx, jvv, mu, done = _ou2_separated(h, K, c, im)
    if done:
        return al, be, w, jxx, jvv, mu
    return _ou2_series(h, K, c, 1.0 / im, np.empty((2, WORK_LEN)))


@njit(cache=True, error_model="numpy")
def _ou2_separated(h, K, c, im):
    """The separated-eigenvalue branches; ``done`` False leaves the step to :func:`_ou2_series`.

    One reciprocal per divisor (``1/mu1``, ``1/mu2``, ``1/d``, ``1/d^2``; ``1/|z|^2``, ``1/dl``),
    multiplied where the formulas divide; the complex branch takes ``sin dl``, ``cos dl`` and
    ``2 sin^2(dl/2)`` from one ``sincos`` of ``dl/2`` (issue 10 C; equal to rounding).
    """
    s = -0.5 * h * c * im
    det = h * h * K * im
    d2 = s * s - det
    scale = max(1.0, s * s)
    if d2 >= _TAU2 * scale:
        d = math.sqrt(d2)
        mu2 = s - d
        mu1 = det / mu2
        if mu1 > MU_MAX:
            return 0.0, 0.0, 0.0, 0.0, 0.0, mu1, True
        # three expm1 calls give every exponential needed (e^{2mu} - 1 = g (g + 2))
        g1 = math.expm1(mu1)
        g2 = math.expm1(mu2)
        i2 = 1.0 / mu2
        i1 = 1.0 / mu1 if mu1 != 0.0 else 0.0
        hd = 0.5 / d
        f1 = g1 * i1 if mu1 != 0.0 else 1.0
        f2 = g2 * i2
        alpha = 0.5 * (f1 + f2)
        beta = (f1 - f2) * hd
        w = ((math.exp(mu1) - math.exp(mu2)) if mu2 < -0.5 else (g1 - g2)) * hd
        p11 = g1 * (g1 + 2.0) * (0.5 * i1) if mu1 != 0.0 else 1.0
        p22 = g2 * (g2 + 2.0) * (0.5 * i2)
        p12 = phi1_real(2.0 * s)
        q4 = hd * hd  # 1/(4 d^2)
        jxx = (p11 - 2.0 * p12 + p22) * q4
        jvv = (mu1 * mu1 * p11 - 2.0 * det * p12 + mu2 * mu2 * p22) * q4
        return alpha, beta, w, jxx, jvv, mu1, True
    if d2 <= -_TAU2 * scale:
        dl = math.sqrt(-d2)
        # e^z - 1 at z = s + i dl and at 2z from one expm1 and one sincos of dl/2
        em = math.expm1(s)
        q = math.sin(0.5 * dl)
        cq = math.cos(0.5 * dl)
        hs = 2.0 * q * q  # 1 - cos dl, without cancellation
        cy = 1.0 - hs
        sy = 2.0 * q * cq
        es = math.exp(s) if s < -0.5 else em + 1.0
        a1 = em * cy - hs  # Re(e^z - 1)
        b1 = es * sy  # Im(e^z - 1)
        r1 = s * s + dl * dl
        idl = 1.0 / dl
        if r1 < 1e-6:
            fr, fi = phi1_complex(s, dl)
            pr, pi = phi1_complex(2.0 * s, 2.0 * dl)
        else:
            ir1 = 1.0 / r1
            fr, fi = (a1 * s + b1 * dl) * ir1, (b1 * s - a1 * dl) * ir1
            # e^{2z} - 1 = (e^z - 1)(e^z + 1)
            a2 = a1 * (a1 + 2.0) - b1 * b1
            b2 = b1 * (a1 + 2.0) + a1 * b1
            x2, y2 = 2.0 * s, 2.0 * dl
            ir2 = 0.25 * ir1
            pr, pi = (a2 * x2 + b2 * y2) * ir2, (b2 * x2 - a2 * y2) * ir2
        w = es * sy * idl
        p12 = em * (em + 2.0) / (2.0 * s) if s != 0.0 else 1.0
        h2 = 0.5 * idl * idl  # 1/(2 dl^2)
        jxx = (p12 - pr) * h2
        re_mu2p = (s * s - dl * dl) * pr - 2.0 * s * dl * pi
        jvv = (det * p12 - re_mu2p) * h2
        return fr, fi * idl, w, jxx, jvv, s, True
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False


@njit(cache=True, error_model="numpy")
def _ou2_series(h, K, c, m, work):
    """Nearly equal eigenvalues of ``hA``: series in ``d^2`` (``work``: scratch, shape ``(2, WORK_LEN)``)."""
    s = -0.5 * h * c / m
    det = h * h * K / m
    d2 = s * s - det
    scale = max(1.0, s * s)
    # nearly equal eigenvalues: series in d^2, as many terms as |d^2|/scale needs
    mu_max = s + math.sqrt(d2) if d2 > 0.0 else s
    if mu_max > MU_MAX:
        return 0.0, 0.0, 0.0, 0.0, 0.0, mu_max
    ratio = abs(d2) / scale
    nt = 1
    if ratio > 0.0:
        if scale == 1.0:
            # |s| <= 1: terms fall like |d^2|^n/(2n)!
            q = 1.0
            while nt < _NT and q * _INVFACT[2 * nt] > 1e-18:
                q *= ratio
                nt += 1
        else:
            nt = min(_NT, 1 + int(math.ceil(-39.0 / math.log(ratio))))
    km = 2 * nt
    i1 = work[0]
    i2 = work[1]
    ik_table(s, km, i1)
    ik_table(2.0 * s, km, i2)
    alpha, beta, jxx, jvv = 0.0, 0.0, 0.0, 0.0
    p = 1.0
    for n in range(nt):
        alpha += p * i1[2 * n] * _INVFACT[2 * n]
        beta += p * i1[2 * n + 1] * _INVFACT[2 * n + 1]
        jxx += p * _S2[n] * i2[2 * n + 2]
        jvv += p * (_C2[n] * i2[2 * n] + 2.0 * s * _CS[n] * i2[2 * n + 1] + s * s * _S2[n] * i2[2 * n + 2])
        p *= d2
    if abs(d2) <= 1.0:
        sh, _ = _sinhc_cosh(d2)
        w = math.exp(s) * sh
    elif d2 > 0.0:
        d = math.sqrt(d2)
        w = 0.5 * (math.exp(s + d) - math.exp(s - d)) / d
    else:
        dl = math.sqrt(-d2)
        w = math.exp(s) * math.sin(dl) / dl
    return alpha, beta, w, jxx, jvv, mu_max
