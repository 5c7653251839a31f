"""Routh array against numpy roots, special cases, symbolic use."""

import numpy as np
import pytest
import sympy as sp

from nanofb.symbolic import hurwitz_conditions, routh_array

z = sp.Symbol("z")


def _root_counts(coeffs, tol=1e-7):
    r = np.roots(np.array([float(c) for c in coeffs]))
    t = tol * np.maximum(np.abs(r), 1e-3)
    return int((r.real > t).sum()), int((abs(r.real) <= t).sum()), int((r.real < -t).sum())


def _clear_of_axis(coeffs, rel=1e-5):
    """numpy's roots decide the half plane reliably (no root near the imaginary axis)."""
    r = np.roots(np.array([float(c) for c in coeffs]))
    return bool(np.all(np.abs(r.real) > rel * np.abs(r)))


def _expand(expr):
    return sp.Poly(sp.expand(expr), z).all_coeffs()


def test_random_float_polynomials_match_numpy_roots():
    rng = np.random.default_rng(2024)
    checked = 0
    for _ in range(1500):
        n = int(rng.integers(1, 10))
        c = rng.normal(size=n + 1) * 10 ** rng.uniform(-2, 2, size=n + 1)
        if not _clear_of_axis(c):
            continue
        r = routh_array(c)
        assert not r.exact
        assert (r.n_rhp, r.n_imag, r.n_lhp) == _root_counts(c), c
        checked += 1
    assert checked > 1400


def test_random_polynomials_from_roots():
    """Products of known linear/quadratic factors: the counts are known exactly."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        factors, rhp, lhp = [], 0, 0
        for _ in range(int(rng.integers(1, 5))):
            re = int(rng.choice([-3, -2, -1, 1, 2]))
            if rng.random() < 0.5:
                factors.append(z - re)
            else:
                factors.append((z - re) ** 2 + int(rng.integers(1, 4)) ** 2)
            deg = sp.degree(factors[-1], z)
            rhp, lhp = (rhp + deg, lhp) if re > 0 else (rhp, lhp + deg)
        r = routh_array(_expand(sp.Mul(*factors)))
        assert r.exact and (r.n_rhp, r.n_imag, r.n_lhp) == (rhp, 0, lhp)


@pytest.mark.parametrize(
    "expr,counts,kind",
    [
        ((z + 1) * (z**2 + 1), (0, 2, 1), "zero_row"),
        ((z**2 + 1) * (z**2 - z + 1) * (z + 2), (2, 2, 1), "zero_row"),
        ((z**2 + 4) * (z - 1) * (z + 1) * (z + 3), (1, 2, 2), "zero_row"),
        ((z**2 + 1) ** 2 * (z + 1), (0, 4, 1), "zero_row"),          # repeated imaginary pair
        ((z**4 + 1) * (z + 3), (2, 0, 3), "zero_row"),                # symmetric, off the axis
        (z**4 + z**3 + 2 * z**2 + 2 * z + 3, (2, 0, 2), "epsilon"),
        (z**3 + 3 * z + 5, (2, 0, 1), "epsilon"),
        (z**2 * (z + 1), (0, 2, 1), "zero_root"),
        (z**3, (0, 3, 0), "zero_root"),
    ],
)
def test_special_cases(expr, counts, kind):
    coeffs = _expand(expr)
    r = routh_array(coeffs)
    assert (r.n_rhp, r.n_imag, r.n_lhp) == counts
    assert kind in [e.kind for e in r.events]
    assert r.is_hurwitz is False
    # float input of the same polynomial gives the same answer (exact restart where needed)
    rf = routh_array([float(c) for c in coeffs])
    assert (rf.n_rhp, rf.n_imag, rf.n_lhp) == counts


def test_epsilon_with_a_symmetric_factor_is_counted_separately():
    """eps alone can miscount when symmetric roots hide without a zero row."""
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(800):
        c = [1] + [int(x) for x in rng.integers(-3, 4, size=int(rng.integers(3, 7)))]
        if c[-1] == 0:
            continue
        r = routh_array(c)
        assert (r.n_rhp, r.n_imag, r.n_lhp) == _root_counts(c, tol=1e-6), c
        found += any(e.kind == "symmetric_factor" for e in r.events)
    assert found > 0


def test_float_near_zero_pivot_restarts_exactly():
    # (z + p)(z^2 + w^2) built in floats: the z^1 row is zero only up to rounding
    c = [float(x) for x in np.poly([-1.9471888932322174, 0.8823814699152238j, -0.8823814699152238j]).real]
    assert c[1] * c[2] != c[3]  # rounding makes the pivot tiny, not zero
    r = routh_array(c)
    assert r.exact and [e.kind for e in r.events][:1] == ["exact_restart"]
    # exact arithmetic on the floats as given: the pivot's sign decides, no root on the axis
    assert r.n_imag == 0 and r.n_rhp in (0, 2)
    # the exactly zero float row of (z + 1)(z^2 + 2) is handled without a restart
    r = routh_array([1.0, 1.0, 2.0, 2.0])
    assert not r.exact and (r.n_rhp, r.n_imag, r.n_lhp) == (0, 2, 1)


def test_regular_array_entries():
    r = routh_array([1, 2, 3, 4])
    assert r.rows == ((1, 3), (2, 4), (1,), (4,))
    assert r.first_column == (1, 2, 1, 4)
    assert r.is_hurwitz and r.degree == 3
    r = routh_array([-1.0, -2.0, -3.0, -4.0])  # same roots, negative leading coefficient
    assert r.is_hurwitz


def test_degree_zero_and_one_and_errors():
    assert routh_array([5.0]).n_rhp == 0 and routh_array([5.0]).degree == 0
    assert routh_array([1.0, -2.0]).n_rhp == 1
    with pytest.raises(ValueError, match="leading coefficient"):
        routh_array([0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="non-finite"):
        routh_array([1.0, np.nan])
    with pytest.raises(ValueError, match="at least one"):
        routh_array([])


def test_symbolic_array_and_conditions():
    a2, a1, a0 = sp.symbols("a2 a1 a0", positive=True)
    r = routh_array([1, a2, a1, a0])
    assert sp.simplify(r.first_column[2] - (a1 * a2 - a0) / a2) == 0
    assert r.n_rhp is None and r.is_hurwitz is None  # sign of a1 a2 - a0 unknown
    h = hurwitz_conditions([1, a2, a1, a0])
    assert sp.simplify(h[1] - (a1 - a0 / a2)) == 0
    # quartic: the generic conditions match numpy roots at random points
    b = sp.symbols("b3 b2 b1 b0")
    h4 = hurwitz_conditions([1, *b])
    fn = sp.lambdify(b, list(h4))
    rng = np.random.default_rng(5)
    for _ in range(300):
        x = rng.uniform(-1, 4, size=4)
        stable = all(np.array(fn(*x)) > 0)
        assert stable == bool(np.all(np.roots([1, *x]).real < 0))


def test_hurwitz_conditions_identically_zero_pivot():
    a = sp.Symbol("a", positive=True)
    h = hurwitz_conditions([1, a, 1, a])  # (s + a)(s^2 + 1): never Hurwitz
    assert h[-1] == 0
