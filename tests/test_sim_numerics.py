"""Building blocks of the kernel: random numbers, Brownian tree, oscillator coefficients, friction laws."""

import math

import mpmath as mp
import numpy as np
import pytest
from scipy import stats
from scipy.linalg import expm

from nanofb.sim import FRICTION_LAWS, friction_force, smooth_tolerance
from nanofb.sim._friction import fric_inv
from nanofb.sim._kernel import _base_increment
from nanofb.sim._ou2 import ou2_coeffs
from nanofb.sim._rng import normals, seed_key

# ---------------------------------------------------------------- random numbers

def test_normals_are_standard_normal():
    n = 200_000
    z = normals(7, np.arange(n) % 100, np.arange(n) // 100, 1, stream=2)
    se = 1 / math.sqrt(n)
    assert abs(z.mean()) < 4 * se
    assert abs(z.var() - 1) < 4 * math.sqrt(2) * se
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # tails (ziggurat base strip and wedges): P(|z| > 3) within 4 standard errors
    p3 = 2 * stats.norm.sf(3)
    assert abs((np.abs(z) > 3).mean() - p3) < 4 * math.sqrt(p3 / n)


def test_streams_are_independent_and_reproducible():
    a = normals(3, 0, np.arange(50_000), 1, stream=0)
    b = normals(3, 1, np.arange(50_000), 1, stream=0)  # next path
    c = normals(3, 0, np.arange(50_000), 1, stream=1)  # other stream, same key
    d = normals(4, 0, np.arange(50_000), 1, stream=0)  # other seed
    lim = 4 / math.sqrt(50_000)
    for other in (b, c, d):
        assert abs(np.corrcoef(a, other)[0, 1]) < lim
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < lim
    np.testing.assert_array_equal(a, normals(3, 0, np.arange(50_000), 1, stream=0))


def test_brownian_tree_bridge_is_consistent():
    sk = seed_key(11)
    dt = 1e-3
    # a base step at depth b is the sum of its two children at depth b + 1 (same root step 8 dt)
    for n in range(16):
        _, _, dw = _base_increment(sk, 2, n, 3, dt)
        _, _, left = _base_increment(sk, 2, 2 * n, 4, dt / 2)
        _, _, right = _base_increment(sk, 2, 2 * n + 1, 4, dt / 2)
        assert left + right == pytest.approx(dw, abs=1e-15)
    # and the increments at depth 3 have variance dt and are uncorrelated
    w = np.array([_base_increment(sk, p, n, 3, dt)[2] for p in range(40) for n in range(500)])
    se = math.sqrt(2 / w.size)
    assert abs(w.var() / dt - 1) < 4 * se
    assert abs(np.corrcoef(w[:-1], w[1:])[0, 1]) < 4 / math.sqrt(w.size)


# ---------------------------------------------------------------- oscillator coefficients

def _reference(h, K, c, m):
    """Same quantities from eigen-decompositions in 80-digit arithmetic."""
    mp.mp.dps = 80
    h, K, c, m = map(mp.mpf, (h, K, c, m))
    s = -h * c / (2 * m)
    det = h * h * K / m
    d2 = s * s - det
    if d2 == 0:
        d2 = mp.mpf(10) ** -70 * max(1, s * s)
    d = mp.sqrt(mp.mpc(d2))
    m1, m2 = s + d, s - d

    def phi(z):
        return mp.expm1(z) / z if z != 0 else mp.mpf(1)

    D2 = (m1 - m2) ** 2
    p11, p12, p22 = phi(2 * m1), phi(m1 + m2), phi(2 * m2)
    vals = [(phi(m1) + phi(m2)) / 2, (phi(m1) - phi(m2)) / (m1 - m2), (mp.exp(m1) - mp.exp(m2)) / (m1 - m2),
            (p11 - 2 * p12 + p22) / D2, (m1**2 * p11 - 2 * m1 * m2 * p12 + m2**2 * p22) / D2]
    return [complex(v).real for v in vals]


M = 5e-11
_CASES = [(h, K, c) for h in (1e-12, 1e-8, 1e-6, 1e-5, 1e-3)
          for c in (0.0, 1e-9, 1e-7, 1e-5, 1e-3, 1 / 3, 1e4)
          for K in (-376.0, -1.0, 0.0, 1e-9, 1.0, 6.0, 378.0)]
_CASES += [(h, 1.0, 2 * math.sqrt(M) * (1 + s * r)) for h in (1e-7, 1e-5, 1e-3)
           for r in (0.0, 1e-14, 1e-8, 1e-6, 1e-3, 0.1, 1.0) for s in (1, -1)]


def test_ou2_coefficients_all_regimes():
    worst = 0.0
    for h, K, c in _CASES:
        got = ou2_coeffs(h, K, c, M)
        if got[5] > 30:  # growth e^30 in one step: refused by design
            continue
        ref = _reference(h, K, c, M)
        err = max(abs(g - r) / max(abs(r), 1e-300) for g, r in zip(got[:5], ref, strict=True))
        worst = max(worst, err)
    assert worst < 1e-9


def test_ou2_coefficients_against_matrix_exponential():
    # independent route: phi1 from the exponential of the augmented matrix, covariance by
    # Van Loan's block exponential, in a regime where both are well conditioned
    h, K, c = 2e-6, 1.0, 3e-5
    al, be, w, jxx, jvv, _ = ou2_coeffs(h, K, c, M)
    A = np.array([[0.0, 1.0], [-K / M, -c / M]]) * h
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2:] = A, np.eye(2)
    phi1 = expm(aug)[:2, 2:]
    s = A.trace() / 2
    N = A - s * np.eye(2)
    np.testing.assert_allclose(phi1, al * np.eye(2) + be * N, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(expm(A)[0, 1], w * h, rtol=1e-10)
    q = np.zeros((2, 2))
    q[1, 1] = 1.0
    vl = expm(np.block([[-A, q], [np.zeros((2, 2)), A.T]]))
    G = vl[2:, 2:].T @ vl[:2, 2:]
    np.testing.assert_allclose([G[0, 0] / h**2, G[1, 1], G[0, 1]], [jxx, jvv, h * w * w / 2], rtol=1e-8)


# ---------------------------------------------------------------- friction laws

PAR = dict(F_f0=10.0, F_f1=1.0, v_1=1.0, v_star=3.0)


def test_smooth_law_equals_paper_law_within_stated_tolerance():
    v = np.logspace(np.log10(0.05), 8, 400)
    fs = friction_force("smooth", v, **PAR)
    fp = friction_force("paper", v, **PAR)
    tol = smooth_tolerance(0.05, F_f0=10.0, F_f1=1.0, v_1=1.0)
    assert tol < 1e-6
    assert np.all(fs[0] - fp[0] >= -1e-12) and np.max(fs[0] - fp[0]) <= tol + 1e-12
    t = 2 * math.exp(-10.0) / 0.05  # v_r / v_min: slopes differ by at most t^2/2 relative
    np.testing.assert_allclose(fs[1], fp[1], rtol=0.5 * t * t * (1 + 1e-6))
    assert smooth_tolerance(3.0, F_f0=10.0, F_f1=1.0, v_1=1.0) < 2.3e-10


def test_smooth_law_is_odd_smooth_increasing_and_exact():
    v = np.concatenate([-np.logspace(-9, 8, 300)[::-1], [0.0], np.logspace(-9, 8, 300)])
    F, dF, d2F = friction_force("smooth", v, **PAR)
    np.testing.assert_allclose(F, -F[::-1], rtol=0, atol=1e-13)
    assert np.all(np.diff(F) > 0) and np.all(dF > 0)
    vr = 2 * math.exp(-10.0)
    ref = [float(mp.asinh(mp.mpf(x) / vr)) for x in v]
    np.testing.assert_allclose(F, ref, rtol=1e-14, atol=1e-300)
    h = 1e-6 * np.maximum(np.abs(v), vr)
    fd = (friction_force("smooth", v + h, **PAR)[0] - friction_force("smooth", v - h, **PAR)[0]) / (2 * h)
    np.testing.assert_allclose(dF, fd, rtol=1e-6)


@pytest.mark.parametrize("name", ["paper", "smooth", "linear"])
def test_inverse_friction(name):
    F = np.linspace(-40, 40, 81) if FRICTION_LAWS[name].defined_for_negative_v else np.linspace(-5, 40, 46)
    v = np.array([fric_inv(FRICTION_LAWS[name].code, f, 10.0, 1.0, 1.0, 3.0) for f in F])
    if name == "paper":
        assert np.all(v > 0)
    np.testing.assert_allclose(friction_force(name, v, **PAR)[0], F, rtol=1e-12, atol=1e-12)


def test_linear_law_is_the_tangent_at_v_star():
    F, dF, d2F = friction_force("linear", np.array([3.0, 4.0]), **PAR)
    Fp, dFp, _ = friction_force("paper", np.array([3.0]), **PAR)
    assert F[0] == pytest.approx(Fp[0]) and dF[0] == pytest.approx(dFp[0]) and d2F[0] == 0
    assert F[1] - F[0] == pytest.approx(dFp[0])
    with pytest.raises(ValueError, match="v > 0"):
        friction_force("paper", np.array([0.0]), **PAR)
