"""The derived error system against independent derivations and numeric eigenvalues."""

import control
import numpy as np
import pytest
import sympy as sp

from nanofb import PRESETS
from nanofb.symbolic import SYMBOLS, error_system, hurwitz_conditions, lattice_phases, numeric_function
from nanofb.symbolic._error_system import KAPPA

S = SYMBOLS
s = sp.Symbol("s")


def _random_values(rng, uncertain):
    """Parameters log-uniform around the paper's, uncertainties up to 20 % of nominal."""
    v = {
        "k_c": 10 ** rng.uniform(-1, 1), "m": 10 ** rng.uniform(-11, -8), "F_f0": rng.uniform(0, 20),
        "F_f1": 10 ** rng.uniform(-1, 1), "F_f2": 10 ** rng.uniform(-1, 1.3), "v_1": 10 ** rng.uniform(-1, 1),
        "a": 10 ** rng.uniform(-1, 0.5), "D_xi": 0.01, "D_eta": 1e-4, "v_star": 10 ** rng.uniform(-0.5, 1),
        "k_x": 10 ** rng.uniform(-1, 1.5), "k_I": 10 ** rng.uniform(-2, 2), "T": 0.1,
        "gamma_ft": 10 ** rng.uniform(-1, 1),
    }
    for k in ("k_c", "F_f0", "F_f1", "F_f2", "v_1", "a"):
        v[f"D{k}"] = rng.uniform(-0.2, 0.2) * abs(v[k]) * uncertain
    v["Dphi"] = rng.uniform(-0.3, 0.3) * uncertain
    return v


def _nonlinear_rhs(e, t, v):
    """Closed loop written independently in numpy, in error coordinates (dx, dv, dxhat, q)."""
    xs = v["v_star"] * t
    x, vel, xhat, q = xs + e[0], v["v_star"] + e[1], xs + e[0] + e[2], e[3]
    ff = (v["F_f0"] + v["F_f1"] * np.log(v["v_star"] / v["v_1"])
          + v["F_f2"] * np.sin(2 * np.pi * xhat / v["a"]))
    u = xs + (ff - v["k_x"] * (xhat - xs) - v["k_I"] * q) / v["k_c"]
    kc, a = v["k_c"] + v["Dk_c"], v["a"] + v["Da"]
    force = (kc * (u - x) - (v["F_f0"] + v["DF_f0"])
             - (v["F_f1"] + v["DF_f1"]) * np.log(vel / (v["v_1"] + v["Dv_1"]))
             - (v["F_f2"] + v["DF_f2"]) * np.sin(2 * np.pi * x / a + v["Dphi"]))
    return np.array([vel - v["v_star"], force / v["m"], -v["gamma_ft"] * e[2], xhat - xs])


@pytest.mark.parametrize("uncertain", [False, True])
def test_A_and_w0_match_finite_differences_of_the_nonlinear_loop(uncertain):
    rng = np.random.default_rng(1 + uncertain)
    es = error_system(uncertain)
    for _ in range(8):
        v = _random_values(rng, uncertain)
        t = rng.uniform(0, 5)
        vals = lattice_phases(v, v["v_star"] * t)
        A = es.A_numeric(vals)
        scale = np.array([1e-6 * v["a"], 1e-6 * v["v_star"], 1e-6 * v["a"], 1e-6 * v["a"]])
        force = abs(v["F_f0"]) + v["F_f1"] * (1 + abs(np.log(v["v_star"] / v["v_1"]))) + v["F_f2"]
        # size of the terms each row of f is a difference of (sets its rounding error)
        row_size = np.array([v["v_star"], force / v["m"], v["gamma_ft"] * v["a"], v["a"] + v["v_star"] * t])
        for j in range(4):
            h = np.zeros(4)
            h[j] = scale[j]
            col = (_nonlinear_rhs(h, t, v) - _nonlinear_rhs(-h, t, v)) / (2 * scale[j])
            # truncation O(h^2) is ~1e-11 relative; rounding ~ eps * row_size / h
            tol = 1e-7 * np.abs(A[:, j]) + 1e-14 * row_size / scale[j]
            np.testing.assert_array_less(np.abs(col - A[:, j]), tol)
        w0 = es.w0_numeric(vals)
        f0 = _nonlinear_rhs(np.zeros(4), t, v)
        # f0 is a difference of forces of size `force`: rounding leaves ~1e-16 * force / m
        np.testing.assert_allclose(w0, f0, rtol=1e-9, atol=1e-13 * force / v["m"])


def test_nominal_A_is_the_hand_derived_matrix():
    es = error_system(False)
    th = S["theta"]
    m, kc, kx, kI, F1, F2, a, vs, g = (S[k] for k in ("m", "k_c", "k_x", "k_I", "F_f1", "F_f2", "a", "v_star",
                                                       "gamma_ft"))
    A = sp.Matrix([
        [0, 1, 0, 0],
        [-(kc + kx) / m, -F1 / (m * vs), (2 * sp.pi * F2 / a * sp.cos(th) - kx) / m, -kI / m],
        [0, 0, -g, 0],
        [1, 0, 1, 0],
    ])
    assert sp.simplify(es.A - A) == sp.zeros(4, 4)
    assert es.w0 == sp.zeros(4, 1)
    assert sp.simplify(es.G[1] - sp.sqrt(S["D_xi"]) / m) == 0


def test_uncertain_dv_row_is_the_hand_derived_row():
    """m d(dv)/dt row from the lead's independent derivation (kappa = k_c'/k_c)."""
    es = error_system(True)
    kc, kx, kI, F2, a = (S[k] for k in ("k_c", "k_x", "k_I", "F_f2", "a"))
    kc_t, F2_t, a_t, F1_t = kc + S["Dk_c"], F2 + S["DF_f2"], a + S["Da"], S["F_f1"] + S["DF_f1"]
    kap = kc_t / kc
    th, thp = S["theta"], S["theta_p"]
    row = sp.Matrix([[
        -kc_t - kap * kx + kap * F2 * 2 * sp.pi / a * sp.cos(th) - F2_t * 2 * sp.pi / a_t * sp.cos(thp),
        -F1_t / S["v_star"],
        kap * (F2 * 2 * sp.pi / a * sp.cos(th) - kx),
        -kap * kI,
    ]])
    assert sp.simplify(S["m"] * es.A[1, :] - row) == sp.zeros(1, 4)


def test_split_kappa_is_an_identity():
    es = error_system(True)
    kappa = (S["k_c"] + S["Dk_c"]) / S["k_c"]
    for c, ck in zip(es.cubic, es.cubic_kappa, strict=True):
        assert sp.simplify(c - ck.subs(KAPPA, kappa)) == 0


@pytest.mark.parametrize("uncertain", [False, True])
def test_charpoly_factors_as_filter_times_cubic(uncertain):
    es = error_system(uncertain)
    cubic = sum(c * s ** (3 - i) for i, c in enumerate(es.cubic))
    assert sp.expand(sp.cancel(es.charpoly.as_expr() - (s + S["gamma_ft"]) * cubic)) == 0


def test_nominal_cubic_is_the_papers_with_one_over_m():
    es = error_system(False)
    m = S["m"]
    paper = (1, S["F_f1"] / (m * S["v_star"]), (S["k_c"] + S["k_x"]) / m, S["k_I"] / m)
    assert all(sp.simplify(a - b) == 0 for a, b in zip(es.cubic, paper, strict=True))
    # the nominal cubic does not depend on the lattice phase
    assert not any(S["theta"] in sp.sympify(c).free_symbols for c in es.cubic)


def test_papers_uncertain_cubic_lacks_one_over_m():
    """Paper: s^3 + w_v s^2 + w_x s + k_I; the derived cubic is m times smaller in each lower term."""
    es = error_system(True)
    w_v = (S["F_f1"] + S["DF_f1"]) / S["v_star"]
    at_zero = {S[k]: 0 for k in ("Dk_c", "DF_f1", "DF_f2", "Da", "Dphi")}
    a2, a0 = es.cubic[1], es.cubic[3]
    assert sp.simplify(a2 - w_v / S["m"]) == 0
    assert sp.simplify(a0.subs(at_zero) - S["k_I"] / S["m"]) == 0
    assert sp.simplify(a2 - w_v) != 0


def test_hurwitz_conditions_reduce_to_kI_without_uncertainties():
    es = error_system(False)
    h = es.hurwitz
    assert len(h) == 3
    assert h[0].is_positive and sp.simplify(h[2] - S["k_I"] / S["m"]) == 0
    (bound,) = sp.solve(sp.numer(sp.together(h[1])), S["k_I"])
    paper = S["F_f1"] * (S["k_c"] + S["k_x"]) / (S["m"] * S["v_star"])
    assert sp.simplify(bound - paper) == 0
    # and the conditions are the generic cubic's Routh column
    a2, a1, a0 = sp.symbols("a2 a1 a0")
    assert sp.simplify(hurwitz_conditions((1, a2, a1, a0))[1] - (a1 - a0 / a2)) == 0


def _scaled_poles(A, v):
    """Poles of a well-scaled realization: dx, dxhat in a, dv in v*, q in a/rate."""
    rate = v["F_f1"] / (v["m"] * v["v_star"])
    D = np.diag([v["a"], v["v_star"], v["a"], v["a"] / rate])
    As = np.linalg.solve(D, A @ D)
    sys = control.ss(As, np.zeros((4, 1)), np.eye(4), np.zeros((4, 1)))
    return np.sort_complex(control.poles(sys))


@pytest.mark.parametrize("uncertain", [False, True])
def test_eigenvalues_match_roots_of_the_derived_polynomial(uncertain):
    rng = np.random.default_rng(10 + uncertain)
    es = error_system(uncertain)
    for _ in range(20):
        v = _random_values(rng, uncertain)
        vals = {**v, "theta": rng.uniform(0, 2 * np.pi), "theta_p": rng.uniform(0, 2 * np.pi)}
        poles = _scaled_poles(es.A_numeric(vals), v)
        roots = np.sort_complex(np.concatenate([np.roots(es.cubic_numeric(vals)), [-v["gamma_ft"]]]))
        big = np.abs(poles).max()
        np.testing.assert_allclose(poles, roots, rtol=1e-6, atol=1e-9 * big)


@pytest.mark.parametrize("uncertain", [False, True])
def test_hurwitz_numeric_agrees_with_eigenvalues(uncertain):
    rng = np.random.default_rng(20 + uncertain)
    es = error_system(uncertain)
    seen = set()
    for _ in range(60):
        v = _random_values(rng, uncertain)
        v["k_I"] = 10 ** rng.uniform(-1, 1) * v["F_f1"] * (v["k_c"] + v["k_x"]) / (v["m"] * v["v_star"])
        vals = {**v, "theta": rng.uniform(0, 2 * np.pi), "theta_p": rng.uniform(0, 2 * np.pi)}
        stable = bool(np.all(es.hurwitz_numeric(vals) > 0))
        poles = _scaled_poles(es.A_numeric(vals), v)
        assert stable == bool(np.all(poles.real < 0))
        seen.add(stable)
    assert seen == {True, False}


def test_numeric_broadcasting_and_missing_keys():
    es = error_system(True)
    v = PRESETS["paper-uncertain"].values()
    vals = {**v, "theta": np.linspace(0, 1, 5)[:, None], "theta_p": np.zeros(3), "k_x": np.ones((1, 3))}
    assert es.A_numeric(vals).shape == (5, 3, 4, 4)
    assert es.cubic_numeric(vals).shape == (5, 3, 4)
    assert es.hurwitz_numeric(vals).shape == (5, 3, 3)
    assert es.w0_numeric(vals).shape == (5, 3, 4)
    assert es.A_numeric(vals).dtype == np.float64
    with pytest.raises(KeyError, match="theta_p"):
        es.A_numeric({**v, "theta": 0.0})
    # lambdified once: the same object is returned for the same expression
    assert numeric_function(es.A) is numeric_function(es.A)


def test_lattice_phases():
    v = PRESETS["paper-uncertain"].values()
    ph = lattice_phases(v, np.array([0.0, 60.0]))
    np.testing.assert_allclose(ph["theta"], 2 * np.pi * np.array([0, 60]) / 0.25)
    np.testing.assert_allclose(ph["theta_p"], 2 * np.pi * np.array([0, 60]) / 0.26 + v["Dphi"])


def test_symbols_cover_every_design_value():
    keys = set(PRESETS["paper-uncertain"].values())
    assert keys | {"theta", "theta_p"} == set(SYMBOLS)
    assert SYMBOLS["m"].is_positive and SYMBOLS["k_I"].is_nonnegative and SYMBOLS["Da"].is_real
    assert SYMBOLS["Da"].is_positive is None
