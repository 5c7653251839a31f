"""Window filter, estimator bias/noise and the algebraic loop, against numeric quadrature."""

import numpy as np
import pytest
import scipy.integrate
import sympy as sp

from nanofb import PRESETS
from nanofb.symbolic import (
    SYMBOLS,
    estimator_lattice_error,
    estimator_loop_slope,
    estimator_noise,
    estimator_static_bias,
    filter_dc_gain,
    numeric_function,
    window_filter_response,
)

S = SYMBOLS
V = PRESETS["paper-feedback"].values()


def _kernel(tau, v):
    return np.exp(-v["gamma_ft"] * tau) / v["T"]


def test_transfer_function_against_quadrature():
    H = sp.lambdify([sp.Symbol("s"), S["T"], S["gamma_ft"]], window_filter_response())
    for T, g in [(0.1, 1.0), (0.02, 30.0), (1.0, 0.2)]:
        v = {"T": T, "gamma_ft": g}
        for s in [0.0 + 1e-9, 3.0, 7.0j, 2.0 + 40.0j]:
            def f(t, s=s, v=v):
                return _kernel(t, v) * np.exp(-s * t)
            re = scipy.integrate.quad(lambda t, f=f: f(t).real, 0, T, limit=200)[0]
            im = scipy.integrate.quad(lambda t, f=f: f(t).imag, 0, T, limit=200)[0]
            assert complex(H(s, T, g)) == pytest.approx(re + 1j * im, rel=1e-9, abs=1e-12)


def test_dc_gain():
    f = numeric_function(filter_dc_gain())
    assert float(f(V)) == pytest.approx((1 - np.exp(-0.1)) / 0.1, rel=1e-14)
    assert float(f(V)) == pytest.approx(0.9516, abs=1e-4)
    assert float(f({**V, "gamma_ft": 0.0})) == 1.0  # finite at gamma_ft = 0 (exprel)


def test_static_bias_and_lattice_error_against_time_domain_filtering():
    """Filter h(t) = (F_bar + F_f2 sin(w t))/k_c by direct quadrature; xhat - x = h - filtered h."""
    v = V
    F_bar = v["F_f0"] + v["F_f1"] * np.log(v["v_star"] / v["v_1"])
    w = 2 * np.pi * v["v_star"] / v["a"]

    def h(t):
        return (F_bar + v["F_f2"] * np.sin(w * t)) / v["k_c"]

    def err(t):
        filt = scipy.integrate.quad(lambda tau: _kernel(tau, v) * h(t - tau), 0, v["T"], limit=200)[0]
        return h(t) - filt

    t = np.linspace(0, 2 * np.pi / w, 64, endpoint=False)
    e = np.array([err(ti) for ti in t])
    mean = e.mean()
    amp = np.abs(np.fft.rfft(e - mean)[1]) * 2 / len(t)
    assert mean == pytest.approx(float(numeric_function(estimator_static_bias())(v)), rel=1e-8)
    assert amp == pytest.approx(float(numeric_function(estimator_lattice_error())(v)), rel=1e-8)
    # 0.05 * 11 nN / k_c ~ 0.5 nm > a/2 for the paper
    assert mean > v["a"] / 2


def test_measurement_noise_against_quadrature_and_sampling():
    f = numeric_function(estimator_noise())
    for T, g in [(0.1, 1.0), (0.01, 50.0), (0.1, 0.0)]:
        v = {**V, "T": T, "gamma_ft": g}
        energy = scipy.integrate.quad(lambda tau, v=v: _kernel(tau, v) ** 2, 0, T)[0]
        assert float(f(v)) == pytest.approx(np.sqrt(v["D_eta"] * energy) / v["k_c"], rel=1e-10)
    # seeded sampling: discretized white noise (variance D/dt per sample) through the window
    v = {**V, "T": 0.01, "gamma_ft": 20.0}
    dt, n = 1e-5, 1000
    k = _kernel(dt * (np.arange(n) + 0.5), v) * dt
    rng = np.random.default_rng(9)
    eta = rng.standard_normal((20000, n)) * np.sqrt(v["D_eta"] / dt)
    samples = eta @ k / v["k_c"]
    sd = float(f(v))
    se = sd / np.sqrt(2 * len(samples))  # standard error of a Gaussian sample standard deviation
    assert abs(samples.std() - sd) < 4 * se + 1e-3 * sd  # + midpoint-rule bias of the kernel


def test_loop_slope_and_nonuniqueness():
    const, swing = estimator_loop_slope()
    assert sp.simplify(const - (S["k_c"] + S["k_x"])) == 0
    assert sp.simplify(swing - 2 * sp.pi * S["F_f2"] / S["a"]) == 0

    def n_solutions(v, c):
        y = np.linspace(-3, 3, 200001)
        g = (v["k_c"] + v["k_x"]) * y - v["F_f2"] * np.sin(2 * np.pi * y / v["a"]) - c
        return int(np.sum(np.sign(g[1:]) != np.sign(g[:-1])))

    assert n_solutions(V, 0.3) > 1                      # 2 pi F_f2/a = 377 > 6: several xhat
    smooth = {**V, "F_f2": 0.2}                         # 2 pi 0.2/0.25 = 5 < 6: unique
    assert all(n_solutions(smooth, c) == 1 for c in (-2.0, 0.1, 1.7))
