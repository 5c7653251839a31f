"""Floquet multipliers: known cases, convergence orders, independent stiff integration."""

import math

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.integrate import solve_ivp

from nanofb import PRESETS
from nanofb.analysis import (
    error_realization,
    floquet,
    floquet_from_matrix,
    frozen_hurwitz_min,
    monodromy,
    periodic_matrix,
)
from nanofb.analysis._expm import expm_batch
from nanofb.analysis._floquet import floquet_spectral_radius


def test_expm_batch_matches_scipy():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(50, 4, 4)) * 3
    E, R = expm_batch(A), sl.expm(A)
    assert np.all(np.abs(E - R).max(axis=(1, 2)) <= 1e-10 * np.abs(R).max(axis=(1, 2)))
    # stiff scaled error-system steps, as used by the Floquet products
    A_fun, P, _ = periodic_matrix(PRESETS["paper-uncertain"], k_x=np.array([0.0, 50.0, 500.0]),
                                  k_I=np.array([1.0, 1e9, 1e11]))
    S = A_fun(np.array([0.1, 0.5]) * P) * (P / 64)
    E, R = expm_batch(S), sl.expm(S)
    assert np.abs(E - R).max() <= 1e-8 * np.abs(R).max()


def mathieu(delta, eps, zeta, eta=0.0):
    """x'' + (2 zeta + eta cos t) x' + (delta + eps cos t) x = 0, period 2 pi."""
    def A_fun(t):
        t = np.asarray(t, dtype=float)
        A = np.zeros(t.shape + (2, 2))
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -(delta + eps * np.cos(t))
        A[..., 1, 1] = -(2 * zeta + eta * np.cos(t))
        return A
    return A_fun


def reference_monodromy(A_fun, period, n):
    sol = solve_ivp(lambda t, y: (A_fun(np.array([t]))[0] @ y.reshape(n, n)).ravel(), (0, period),
                    np.eye(n).ravel(), method="DOP853", rtol=1e-13, atol=1e-14)
    return sol.y[:, -1].reshape(n, n)


def test_constant_coefficients_give_exp_of_eigenvalues():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(3, 3)) - 3 * np.eye(3)
    res = floquet_from_matrix(lambda t: np.broadcast_to(A, np.shape(t) + (3, 3)), 1.7, n_sub=8)
    expected = np.exp(np.linalg.eigvals(A) * 1.7)
    for z in expected:
        assert np.min(np.abs(res.multipliers - z)) < 1e-12
    assert res.det_error < 1e-12
    assert res.trace_integral == pytest.approx(np.trace(A) * 1.7, rel=1e-13)


def test_scalar_periodic_coefficient_has_the_averaged_multiplier():
    c, d = 0.3, 2.0  # x' = -(c + d cos t) x: mu = exp(-2 pi c) exactly
    A_fun = lambda t: (-(c + d * np.cos(np.asarray(t))))[..., None, None]  # noqa: E731
    for method in ("midpoint", "cf4"):
        res = floquet_from_matrix(A_fun, 2 * math.pi, n_sub=32, method=method)
        assert res.multipliers[0].real == pytest.approx(math.exp(-2 * math.pi * c), rel=1e-13)


@pytest.mark.parametrize("case", [(1.2, 0.8, 0.05, 0.0), (0.25, 0.3, 0.02, 0.1), (2.0, 1.5, 0.1, 0.3)])
def test_mathieu_against_dop853(case):
    A_fun = mathieu(*case)
    M_ref = reference_monodromy(A_fun, 2 * math.pi, 2)
    mu_ref = np.linalg.eigvals(M_ref)
    res = floquet_from_matrix(A_fun, 2 * math.pi, n_sub=256, method="cf4")
    for z in mu_ref:
        assert np.min(np.abs(res.multipliers - z)) < 1e-9 * max(1.0, abs(z))
    # Liouville: log|det M| = int tr A = -4 pi zeta
    assert res.trace_integral == pytest.approx(-4 * math.pi * case[2], rel=1e-12)
    assert res.det_error < 1e-10


@pytest.mark.parametrize("method,order", [("midpoint", 2), ("cf4", 4)])
def test_measured_convergence_order(method, order):
    A_fun = mathieu(1.2, 0.8, 0.05, 0.2)
    M_ref = reference_monodromy(A_fun, 2 * math.pi, 2)
    ns = np.array([8, 16, 32, 64])
    errs = [np.abs(monodromy(A_fun, 2 * math.pi, n_sub=n, method=method) - M_ref).max() for n in ns]
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.3


def test_nominal_physical_system_multipliers_are_exp_of_poles():
    d = PRESETS["paper-feedback"]
    res = floquet(d)
    P = d.plant.a / d.motion.v_star
    poles = error_realization(d).poles()
    slow = np.exp(poles[np.abs(poles) < 1e3] * P)  # the velocity mode underflows to exp(-5.6e8)
    # tolerance: each step exponential squares ~21 times (h F_f1/(m v*) = 8.7e6), which amplifies
    # rounding to ~5e-10 per step; 64 steps give a few 1e-8 (measured 1.8e-8)
    for z in slow:
        assert np.min(np.abs(res.multipliers - z)) < 1e-7 * abs(z)
    assert np.isnan(res.det_error) and "underflows" in res.message
    assert res.frozen_stable and res.stable


def radau_multipliers(design, **gains):
    A_fun, P, _ = periodic_matrix(design, **gains)
    eye = np.eye(4)
    sol = solve_ivp(lambda t, y: (A_fun(np.array([t]))[0] @ y.reshape(4, 4)).ravel(), (0, P), eye.ravel(),
                    method="Radau", rtol=1e-10, atol=1e-13,
                    jac=lambda t, y: np.kron(A_fun(np.array([t]))[0], eye))
    mu = np.linalg.eigvals(sol.y[:, -1].reshape(4, 4))
    return mu[np.abs(mu) > 1e-8]


@pytest.mark.parametrize("k_I", [1.0, 500.0])
def test_uncertain_realization_against_radau(k_I):
    """Stiff periodic system: product of exponentials vs an implicit integration (independent)."""
    d = PRESETS["paper-uncertain"]
    res = floquet(d, k_I=k_I)
    for z in radau_multipliers(d, k_I=k_I):
        assert np.min(np.abs(res.multipliers - z)) < 1e-6 * abs(z)
    assert res.frozen_stable is False     # W_x(theta) < 0 over part of the period
    if k_I == 1.0:
        assert res.stable                 # ... yet the periodic system is stable: they differ
    else:
        assert not res.stable             # parametric resonance: slow pair at half the lattice frequency
        assert res.multipliers[0].real < -1


def test_frozen_minimum_is_exact_over_theta():
    d = PRESETS["paper-uncertain"].with_gains(k_x=30.0)
    from nanofb.symbolic import error_system

    th = np.linspace(0, 2 * np.pi, 20001)
    dense = error_system(True).hurwitz_numeric({**d.values(), "theta": th, "theta_p": th + 0.0}).min(axis=0)
    exact = frozen_hurwitz_min(d)
    assert np.all(exact <= dense + 1e-9 * np.abs(dense))
    assert np.all(dense - exact <= 1e-6 * np.abs(dense))


def test_region_radius_matches_single_calls():
    d = PRESETS["paper-uncertain"]
    kx = np.array([0.0, 20.0, 60.0])
    kI = np.array([1.0, 500.0, 1e10])
    rad = floquet_spectral_radius(d, k_x=kx, k_I=kI, n_sub=32, progress=False)
    for i in range(3):
        one = floquet(d, k_x=kx[i], k_I=kI[i], n_sub=32, estimate_error=False)
        assert rad[i] == pytest.approx(one.spectral_radius, rel=1e-12)
