"""The algebraic loop of the paper's estimator and law: counting and tracking its roots.

With ``xhat = u - Fhat/k_c`` and the paper's law ``u(xhat)``, the estimate at a
sample solves ``K y - F_f2 sin(2 pi y/a) = rhs`` (``K = k_c + k_x + k_I Ts/2``),
which has a unique root for every ``rhs`` only when ``2 pi F_f2/a <= K``; for
the paper ``377 > 6`` and about 40 roots exist.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["loop_root_count", "nearest_roots", "nearest_root", "root_count", "root_constants",
           "count_constants"]


def count_constants(K: float, A: float, a: float) -> tuple[float, float]:
    """``(H, period)`` of :func:`loop_root_count`; ``H = -inf`` when the root is always unique."""
    rho = K * a / (2.0 * math.pi * A) if A > 0 else math.inf
    if rho >= 1.0:
        return -math.inf, K * a
    y1 = a * math.acos(rho) / (2.0 * math.pi)
    return A * math.sqrt(1.0 - rho * rho) - K * y1, K * a


@njit(cache=True, error_model="numpy")
def root_count(rhs, H, period):
    """:func:`loop_root_count` of one ``rhs`` from :func:`count_constants` (same arithmetic)."""
    if H == -math.inf:
        return 1.0
    return 1.0 + 2.0 * max(math.floor((rhs + H) / period) - math.ceil((rhs - H) / period) + 1.0, 0.0)


def loop_root_count(rhs: np.ndarray, *, K: float, A: float, a: float) -> np.ndarray:
    """Number of real solutions ``y`` of ``K y - A sin(2 pi y/a) = rhs`` (``K > 0``).

    Closed form: with ``rho = K a/(2 pi A)``, the function is monotone when
    ``rho >= 1`` (one root); otherwise it decreases on
    ``(j a - y1, j a + y1)``, ``y1 = a arccos(rho)/(2 pi)``, over the values
    ``K j a +- H``, ``H = A sqrt(1 - rho^2) - K y1``, and the count is
    ``1 + 2 #{j : |rhs - K j a| < H}`` (generic ``rhs``).
    """
    rhs = np.asarray(rhs, dtype=float)
    H, period = count_constants(K, A, a)
    if H == -math.inf:
        return np.ones(rhs.shape, dtype=np.int64)
    hi = np.floor((rhs + H) / period)
    lo = np.ceil((rhs - H) / period)
    return (1 + 2 * np.maximum(hi - lo + 1, 0)).astype(np.int64)


@njit(cache=True, error_model="numpy")
def _g(y, K, A, b, r):
    return K * y - A * math.sin(b * y) - r


@njit(cache=True, error_model="numpy")
def _newton(lo, glo, hi, y, gy, K, A, b, r):
    """Root of the monotone ``g`` on ``[lo, hi]`` (a sign change, ``glo = g(lo)``) by safeguarded Newton.

    Starts from ``y`` with ``gy = g(y)`` and falls back to bisection when a step leaves the
    bracket. Stops when the step is below ``1e-15 |y|``, or when the error of the new iterate,
    bounded by ``|g''|max d^2/(2 |g'|)`` after a Newton step ``d``, is.
    """
    half_curv = 0.5 * A * b * b
    for _ in range(200):
        if gy == 0.0:
            return y
        if (gy > 0.0) == (glo > 0.0):
            lo, glo = y, gy
        else:
            hi = y
        dg = K - A * b * math.cos(b * y)
        yn = y - gy / dg if dg != 0.0 else 0.5 * (lo + hi)
        newton = lo < yn < hi
        if not newton:
            yn = 0.5 * (lo + hi)
        d = yn - y
        tol = 1e-15 * (abs(y) + 1e-300)
        if abs(d) <= tol or (newton and d * d * half_curv <= tol * abs(dg)) or hi - lo <= 0.4 * tol:
            return yn
        y = yn
        gy = _g(y, K, A, b, r)
    return y


@njit(cache=True, error_model="numpy")
def _own_piece(yp, lo, hi, increasing, K, A, b, r):
    """Root in the monotone piece ``[lo, hi]`` that holds ``yp``, by Newton from ``yp``; NaN if none.

    ``g(yp)`` and the monotonicity tell on which side of ``yp`` a root can lie, so one edge
    value decides whether there is one (the root moves little between samples).
    """
    gp = _g(yp, K, A, b, r)
    if gp == 0.0:
        return yp
    if (gp > 0.0) == increasing:  # the root is left of yp
        ge = _g(lo, K, A, b, r)
        if ge == 0.0:
            return lo
        return _newton(lo, ge, yp, yp, gp, K, A, b, r) if (ge > 0.0) != (gp > 0.0) else math.nan
    ge = _g(hi, K, A, b, r)
    if ge == 0.0:
        return hi
    return _newton(yp, gp, hi, yp, gp, K, A, b, r) if (ge > 0.0) != (gp > 0.0) else math.nan


@njit(cache=True, error_model="numpy")
def _edge(m, a, y1):
    """Boundary ``e_m`` of the monotone pieces: ``e_2j = j a - y1``, ``e_2j+1 = j a + y1``."""
    j = m // 2
    return j * a + (y1 if m - 2 * j == 1 else -y1)


@njit(cache=True, error_model="numpy")
def root_constants(K, A, a):
    """``(b, y1, lmin)`` of :func:`nearest_root`: ``2 pi/a``, half the piece width, the shortest piece.

    ``y1 = -1`` when ``g`` is monotone (``A b <= K``).
    """
    b = 2.0 * math.pi / a
    if A * b <= K:
        return b, -1.0, 0.0
    y1 = math.acos(K / (A * b)) / b
    return b, y1, min(2.0 * y1, a - 2.0 * y1)


@njit(cache=True, error_model="numpy")
def nearest_root(r, yprev, K, A, a, b, y1, lmin):
    """Root of ``K y - A sin(b y) = r`` nearest to ``yprev`` (constants from :func:`root_constants`).

    NaN for a non-finite ``r``.
    """
    if not math.isfinite(r):
        return math.nan
    lo_all, hi_all = (r - A) / K, (r + A) / K
    yp = min(max(yprev, lo_all), hi_all)  # all roots lie in [lo_all, hi_all]
    if y1 < 0.0:  # g increasing: one root, in [lo_all, hi_all]
        lo, hi = lo_all - 1e-12, hi_all + 1e-12
        y = _own_piece(yp, lo, hi, True, K, A, b, r)
        if math.isfinite(y):
            return y
        mid = 0.5 * (lo + hi)  # rounding hid the sign change at yp's side
        return _newton(lo, _g(lo, K, A, b, r), hi, mid, _g(mid, K, A, b, r), K, A, b, r)
    j = math.floor((yp + y1) / a)
    m0 = 2 * j if yp < j * a + y1 else 2 * j + 1  # even pieces (around a lattice point) decrease
    best = _own_piece(yp, _edge(m0, a, y1), _edge(m0 + 1, a, y1), m0 % 2 == 1, K, A, b, r)
    bestd = abs(best - yp) if math.isfinite(best) else math.inf
    if not math.isfinite(best):
        best = yp
    for ring in range(1, 1000000):
        if (ring - 1) * lmin > bestd:
            break
        inside = False
        for m in (m0 - ring, m0 + ring):
            lo, hi = _edge(m, a, y1), _edge(m + 1, a, y1)
            if hi < lo_all or lo > hi_all:
                continue
            inside = True
            if (lo - yp if yp < lo else (yp - hi if yp > hi else 0.0)) >= bestd:
                continue  # this piece cannot hold a nearer root
            glo, ghi = _g(lo, K, A, b, r), _g(hi, K, A, b, r)
            if (glo <= 0.0) != (ghi <= 0.0) or glo == 0.0:
                mid = 0.5 * (lo + hi)
                y = _newton(lo, glo, hi, mid, _g(mid, K, A, b, r), K, A, b, r)
                if abs(y - yp) < bestd:
                    best, bestd = y, abs(y - yp)
        if not inside and bestd < math.inf:
            break
    return best


@njit(cache=True, error_model="numpy")
def nearest_roots(rhs, yprev, K, A, a):
    """Root of ``K y - A sin(2 pi y/a) = rhs`` nearest to ``yprev``, elementwise (``K > 0``).

    ``g(y) = K y - A sin(2 pi y/a)`` is monotone on the pieces ``[e_m, e_m+1]``
    between its critical points; pieces are visited outward from the one
    holding ``yprev`` until no unvisited piece can hold a nearer root.
    """
    out = np.empty(rhs.shape[0])
    b, y1, lmin = root_constants(K, A, a)
    for i in range(rhs.shape[0]):
        out[i] = nearest_root(rhs[i], yprev[i], K, A, a, b, y1, lmin)
    return out
