"""Measured facts about Langevin schemes at gamma h >> 1 (issue 4, Integrator section).

The oscillator is the tip with friction linearized at ``v*`` under the
ideal feedback without integral action: ``m dv = (-K x - c v + f) dt + sigma dW``
with the paper's ``m = 5e-11 kg``, ``K = k_c + k_x = 6 N/m``, ``c = F_f1/v*``,
so ``gamma = c/m = 6.7e9 1/s``, ``omega0 = sqrt(K/m) = 3.5e5 1/s`` and the
position relaxation time ``c/K = 0.056 s``. Each scheme is checked twice:

* its exact law (:func:`scheme_law`, the affine recursion extracted from the
  scheme's own step) against closed forms derived independently (docstrings);
* seeded Monte Carlo runs of the scheme, started in the exact stationary law,
  against the exact statistics. Position statistics use the standard error
  of the estimator under the null hypothesis "the scheme is exact", computed
  from the exact autocorrelation by Isserlis' theorem (this is the effective
  sample size), or the spread of the per-path estimates across the
  independent paths if larger. Velocity statistics use the per-path spread
  (a scheme's velocity can be correlated from step to step even when the true
  one is not: GJF's alternates in sign). Tolerance: 4 standard errors.

Measured (see ``docs/benchmarks.md``): EM is unstable (spectral radius
``gamma h - 1``); drift-implicit Euler keeps positions but its ``Var v`` is
``2/(2 + gamma h)`` of the exact one; BAOAB keeps ``Var x`` exactly but its
position dynamics runs ``(gamma h/2) coth(gamma h/2)`` times too fast; BAOAB
and GJF are both *unstable* once ``h omega0 > 2`` (``gamma h > 3.8e4`` here),
and their on-step ``Var v`` is ``1 - (h omega0)^2/4`` of the exact one; the
Ermak-Buckholz update is right everywhere to ``O(h K/c)``; the kernel's
exponential scheme matches the exact sampled-data law.
"""

import math
from dataclasses import replace
from functools import cache

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import solve_continuous_lyapunov

from nanofb import PRESETS
from nanofb.sim import StepControl, simulate
from nanofb.sim._langevin_ref import (
    LANGEVIN_SCHEMES,
    Oscillator,
    eb_covariance,
    run_scheme,
    scheme_law,
    zoh_loop_law,
)

WEAK = PRESETS["weak-noise"]
OSC = replace(Oscillator.from_design(WEAK), f=-3.0)  # stationary mean f/K = -0.5 nm
TAU = OSC.relaxation_time
GH = (1e2, 1e3, 1e4, 1e5, 1e6)
NSE = 4.0


def _h(gh: float) -> float:
    return gh / OSC.gamma


# ---------------------------------------------------------------- statistics with standard errors


def _isserlis_se(c: np.ndarray, n_paths: int, k: int = 0) -> float:
    """SE of the lag-``k`` autocovariance estimate from ``n_paths`` paths of ``len(c)`` samples.

    ``c[d]`` is the exact autocovariance at lag ``d`` samples. For a Gaussian
    process ``Cov(x_i x_{i+k}, x_j x_{j+k}) = C(i-j)^2 + C(i-j+k) C(i-j-k)``.
    """
    N = len(c) - k
    d = np.arange(-(N - 1), N)
    C = lambda j: c[np.minimum(np.abs(j), len(c) - 1)] * (np.abs(j) < len(c))  # noqa: E731
    s = np.sum((N - np.abs(d)) * (C(d) ** 2 + C(d + k) * C(d - k)))
    return math.sqrt(s / N**2 / n_paths)


def _acov(X: np.ndarray, mean, k: int) -> tuple[float, float]:
    """Lag-``k`` autocovariance over paths and times, and the SE from the per-path spread."""
    d = X - mean
    per = (d[:, : d.shape[1] - k] * d[:, k:]).mean(axis=1)
    return float(per.mean()), float(per.std(ddof=1) / math.sqrt(len(per)))


def _check_x(X, mean, exact_c, lags):
    """Assert Var x and C_x at ``lags`` (samples) within NSE standard errors of ``exact_c``."""
    n = X.shape[0]
    for k in (0, *lags):
        est, se_emp = _acov(X, mean, k)
        se = max(_isserlis_se(exact_c, n, k), se_emp)
        assert abs(est - exact_c[k]) < NSE * se, (k, est / exact_c[0], se / exact_c[0])
        assert se < 0.06 * exact_c[0]  # the test has power: a 25 % error would fail


def _var_v(V) -> tuple[float, float]:
    per = (V**2).mean(axis=1)
    return float(per.mean() / OSC.var_v), float(per.std(ddof=1) / math.sqrt(len(per)) / OSC.var_v)


@cache
def _mc(name: str, gh: float, n_paths: int, n_tau: float, seed: int):
    """Run a scheme for ``n_tau`` relaxation times, outputs every tau/10."""
    h = _h(gh)
    every = max(1, int(round(TAU / (10 * h))))
    n_out = int(round(n_tau * 10))
    return run_scheme(name, OSC, h, n_steps=every * n_out, n_paths=n_paths, seed=seed, every=every)


def _exact_c(r) -> np.ndarray:
    return OSC.autocorrelation(r.t)


# ---------------------------------------------------------------- closed forms of the exact process

OSCS = {
    "tip (overdamped, gamma/omega0 = 2e4)": OSC,
    "underdamped": Oscillator(m=1.0, K=4.0, c=0.5, sigma=0.3, f=1.0),
    "critical": Oscillator(m=1.0, K=4.0, c=4.0, sigma=0.3),
}


def _scaled(o: Oscillator):
    A = np.array([[0.0, 1.0], [-o.K / o.m, -o.c / o.m]])
    S = np.diag([math.sqrt(o.var_x), math.sqrt(o.var_v)])
    T0 = min(o.relaxation_time, 1.0 / o.omega0)
    As = T0 * np.linalg.solve(S, A @ S)
    Qs = T0 * np.linalg.solve(S, np.linalg.solve(S, np.diag([0.0, o.sigma**2 / o.m**2])).T)
    return As, Qs, T0


@pytest.mark.parametrize("label", OSCS)
def test_exact_covariance_and_autocorrelation_match_lyapunov_and_expm(label):
    o = OSCS[label]
    As, Qs, T0 = _scaled(o)
    Ps = solve_continuous_lyapunov(As, -Qs)  # in double: ~4e-9 off for the tip's stiff matrix (trap 3)
    np.testing.assert_allclose(Ps, np.eye(2), rtol=0, atol=1e-8)  # Vx, Vv exact, no x-v correlation
    Ps = np.eye(2)
    taus = np.array([0.0, 0.1, 0.5, 1.0, 2.0, 5.0]) * max(o.relaxation_time, 1.0 / o.omega0)
    mp.mp.dps = 40  # e^{A t} in 40 digits: double-precision expm loses ~1e-8 on this stiff matrix
    ref = [float((mp.expm(mp.matrix(As.tolist()) * (t / T0)) * mp.matrix(Ps.tolist()))[0, 0]) for t in taus]
    np.testing.assert_allclose(o.autocorrelation(taus) / o.var_x, ref, rtol=1e-10, atol=1e-14)
    # integrated autocorrelation time c/K (trapezoid on a fine grid)
    t = np.linspace(0.0, 40.0 * max(o.relaxation_time, 1.0 / o.omega0, 2.0 / o.gamma), 400001)
    c = o.autocorrelation(t) / o.var_x
    assert np.sum((c[1:] + c[:-1]) * 0.5 * np.diff(t)) == pytest.approx(o.relaxation_time, rel=1e-6)


@pytest.mark.parametrize("gh", [1e-2, 1.0, 30.0, 1e6])
def test_ou_step_covariance_matches_quadrature(gh):
    o, h = OSC, _h(gh)
    g, q = o.gamma, o.sigma**2 / o.m**2  # noise of v per unit time
    kern = {  # e^{A s} (0, 1)^T for dx = v, dv = -gamma v: (g_x, g_v)
        "xx": lambda u: ((1 - math.exp(-u)) / g) ** 2,
        "xv": lambda u: (1 - math.exp(-u)) / g * math.exp(-u),
        "vv": lambda u: math.exp(-2 * u),
    }
    cut = min(gh, 60.0)
    ref = {}
    for key, f in kern.items():
        val = quad(f, 0.0, cut, epsabs=0, epsrel=1e-12, limit=200)[0]
        if gh > cut:
            val += quad(f, cut, gh, epsabs=0, epsrel=1e-12, limit=200)[0]
        ref[key] = q * val / g
    vxx, vxv, vvv = eb_covariance(o, h)
    np.testing.assert_allclose([vxx, vxv, vvv], [ref["xx"], ref["xv"], ref["vv"]], rtol=1e-7)


# ---------------------------------------------------------------- the schemes' exact laws vs closed forms


@pytest.mark.parametrize("gh", GH)
def test_scheme_laws_match_closed_forms(gh):
    h = _h(gh)
    eps = h * OSC.K / OSC.c  # step in units of the position relaxation time
    hw = h * OSC.omega0
    em, im, ba, gj, eb = (scheme_law(n, OSC, h) for n in LANGEVIN_SCHEMES)
    # (a) EM: the velocity mode is multiplied by 1 - gamma h
    assert not em.stable and em.spectral_radius == pytest.approx(gh - 1.0, rel=1e-6)
    # (b) implicit Euler: v' ~ (m v + sigma sqrt(h) xi)/(m + c h) -> Var v = 2/(2 + gamma h); x to O(eps)
    assert im.P[1, 1] == pytest.approx(2.0 / (2.0 + gh), rel=2 * eps + 1e-6)
    assert abs(im.P[0, 0] - 1.0) < eps and abs(im.tau_int() / TAU - 1.0) < eps
    # (c), (e): BAOAB and GJF sample Var x of a harmonic force exactly; on-step Var v = 1 - (h omega0)^2/4
    for law in (ba, gj):
        assert law.stable == (hw < 2.0)
        if law.stable:
            assert law.P[0, 0] == pytest.approx(1.0, rel=1e-8)
            assert law.P[1, 1] == pytest.approx(1.0 - hw**2 / 4.0, rel=1e-8)
    if ba.stable:  # BAOAB mobility under a constant force is (h^2/2m) coth(gamma h/2), not h/c
        s = 0.5 * gh / math.tanh(0.5 * gh)
        assert ba.tau_int() * s / TAU == pytest.approx(1.0, rel=2 * eps * s + 1e-6)
        assert gj.tau_int() / TAU == pytest.approx(1.0, abs=eps)
    # (d) Ermak-Buckholz: frozen force over the step is an Euler step of the slow motion: O(eps)
    assert eb.stable and abs(eb.P[0, 0] - 1.0) < eps and eb.P[1, 1] == pytest.approx(1.0, abs=eps)
    assert abs(eb.tau_int() / TAU - 1.0) < eps
    k = int(round(TAU / h))
    assert abs(eb.autocorrelation([k])[0] - OSC.autocorrelation(k * h) / OSC.var_x) < eps


@pytest.mark.parametrize("name", ["baoab", "gjf"])
def test_verlet_type_schemes_are_stable_exactly_below_h_omega0_2(name):
    h2 = 2.0 / OSC.omega0  # gamma h = 3.8e4 for the tip
    assert scheme_law(name, OSC, 0.999 * h2).stable
    assert not scheme_law(name, OSC, 1.001 * h2).stable


# ---------------------------------------------------------------- Monte Carlo: the facts (a)-(e)


@pytest.mark.parametrize("gh", [1e2, 1e4, 1e6])
def test_a_euler_maruyama_blows_up_within_a_few_steps(gh):
    r = run_scheme("euler-maruyama", OSC, _h(gh), n_steps=30, n_paths=50, seed=1)
    dev = np.abs(r.x[:, 10] - OSC.mean_x) / math.sqrt(OSC.var_x)
    assert np.all(~np.isfinite(dev) | (dev > 1e10))  # after 10 steps every path is gone
    if gh >= 1e4:
        assert np.all((r.diverged_at > 0) & (r.diverged_at <= 30))


@pytest.mark.parametrize("gh", [1e2, 1e4, 1e6])
def test_b_implicit_euler_keeps_positions_but_wipes_out_velocity_variance(gh):
    if gh == 1e2:  # position relaxation = 3.7e6 steps: only the (fast) velocity law is sampled here
        r = run_scheme("implicit-euler", OSC, _h(gh), n_steps=200, n_paths=4000, seed=2, every=20)
        V = r.v[:, 1:]
    else:
        r = _mc("implicit-euler", gh, 700 if gh < 1e6 else 1000, 1.5 if gh < 1e6 else 20.0, 3)
        _check_x(r.x, OSC.mean_x, _exact_c(r), (2, 5, 10))
        V = r.v[:, 1:]
    vv, se = _var_v(V)
    assert abs(vv - 2.0 / (2.0 + gh)) < NSE * se
    assert vv < 0.03 and (gh < 1e3 or vv < 1e-2)  # "below 1e-2 of exact" holds for gamma h > 198 only


@pytest.mark.parametrize("gh", [1e3, 1e4])
def test_c_baoab_keeps_the_invariant_measure_but_runs_too_fast(gh):
    h = _h(gh)
    s = 0.5 * gh / math.tanh(0.5 * gh)  # predicted speed-up of the position dynamics
    lag = max(1, int(round(TAU / (s * h))))  # one *BAOAB* relaxation time, in steps
    r = run_scheme("baoab", OSC, h, n_steps=40 * lag, n_paths=1000, seed=4, every=lag)
    X, V = r.x, r.v[:, 1:]
    vx, se_vx = _acov(X, OSC.mean_x, 0)
    c1, se_c1 = _acov(X, OSC.mean_x, 1)
    assert abs(vx / OSC.var_x - 1.0) < NSE * se_vx / OSC.var_x
    vv, se_vv = _var_v(V)
    assert abs(vv - (1.0 - (h * OSC.omega0) ** 2 / 4.0)) < NSE * se_vv
    # measured speed-up from rho = C(lag)/C(0): s_hat = -ln(rho) TAU/(lag h); SE by the delta method
    rho = c1 / vx
    s_hat = -math.log(rho) * TAU / (lag * h)
    se_s = (se_c1 / vx) / rho * TAU / (lag * h)
    assert abs(s_hat - s) < NSE * se_s + 2 * s * (lag * h / TAU) * s  # + O(eps s) of the slow rate
    assert s_hat > 400
    # so at a lag of one true relaxation time the position autocorrelation is off by >> SE
    exact = OSC.autocorrelation(lag * h) / OSC.var_x  # at this lag, ~1 for the exact process
    assert (exact - rho) > 50 * se_c1 / vx


@pytest.mark.parametrize(("name", "gh", "n"), [("baoab", 1e5, 200), ("gjf", 1e5, 30000), ("gjf", 1e6, 5000)])
def test_c_e_baoab_and_gjf_diverge_at_h_omega0_above_2(name, gh, n):
    law = scheme_law(name, OSC, _h(gh))
    r = run_scheme(name, OSC, _h(gh), n_steps=n, n_paths=40, seed=5, every=n)
    if name == "baoab":  # rho = 12.5 per step: gone within ~100 steps
        assert np.all((r.diverged_at > 0) & (r.diverged_at < n))
        return
    # GJF: the unstable mode (root ~ -1 - (h K/c - 4/(gamma h))) is the velocity; its predicted variance
    P = np.eye(2)
    for _ in range(n):
        P = law.M @ P @ law.M.T + law.L @ law.L.T
    assert P[1, 1] > 1e6
    vv = np.mean(r.v[:, -1] ** 2) / OSC.var_v  # 40 paths: chi-square spread ~ 22 %
    assert 0.5 < vv / P[1, 1] < 2.0


@pytest.mark.parametrize("gh", [1e4, 1e6])
def test_d_ermak_buckholz_keeps_positions_velocities_and_dynamics(gh):
    r = _mc("ermak-buckholz", gh, 700 if gh < 1e6 else 1000, 1.5 if gh < 1e6 else 20.0, 6)
    _check_x(r.x, OSC.mean_x, _exact_c(r), (2, 5, 10))
    vv, se = _var_v(r.v[:, 1:])
    assert abs(vv - 1.0) < NSE * se and se < 0.02


def test_e_gjf_keeps_positions_and_dynamics_its_velocity_variance_is_low():
    gh = 1e4
    r = _mc("gjf", gh, 1000, 2.0, 7)
    _check_x(r.x, OSC.mean_x, _exact_c(r), (2, 5, 10))
    vv, se = _var_v(r.v[:, 1:])
    hw = _h(gh) * OSC.omega0
    assert abs(vv - (1.0 - hw**2 / 4.0)) < NSE * se
    assert 1.0 - vv > 5 * se  # 6.8 % low, measurably


# ---------------------------------------------------------------- (f) the kernel's exponential scheme

TS = 1.5e-4  # controller period = the step at gamma h = 1e6
DESIGN_F = replace(WEAK, plant=replace(WEAK.plant, F_f2=0.0, D_eta=0.0)).with_gains(k_I=0.0)


def _zoh_law():
    p = DESIGN_F.plant
    return zoh_loop_law(Oscillator(m=p.m, K=p.k_c, c=OSC.c, sigma=OSC.sigma), DESIGN_F.controller.k_x, TS)


def test_zoh_reference_is_close_to_the_continuous_loop():
    # without feedback it is the exact sampling of the open-loop oscillator (closed form)
    p = DESIGN_F.plant
    ol = Oscillator(m=p.m, K=p.k_c, c=OSC.c, sigma=OSC.sigma)
    law0 = zoh_loop_law(ol, 0.0, TS)
    np.testing.assert_allclose(law0.P, np.eye(2), rtol=0, atol=1e-9)
    lags = np.array([1, 100, 1000, 5000])
    # expm of the stiff augmented matrix is good to ~1e-11 per sample; 5000 samples accumulate ~4e-8
    ref = ol.autocorrelation(lags * TS) / ol.var_x
    np.testing.assert_allclose(law0.autocorrelation(lags), ref, rtol=1e-7)
    law = _zoh_law()
    P = law.P
    eps = TS * DESIGN_F.controller.k_x / OSC.c
    assert abs(P[0, 0] - 1.0) < eps and abs(P[1, 1] - 1.0) < 1e-6


@pytest.mark.parametrize("gh", [1e6, 1e5])
def test_f_kernel_exponential_matches_the_exact_sampled_loop(gh):
    dt = TS / round(TS / _h(gh))
    assert dt * OSC.gamma == pytest.approx(gh, rel=1e-9)
    every = 37  # outputs every 37 Ts = 0.1 relaxation times
    res = simulate(DESIGN_F, controller="ideal", friction="linear", t_end=every * TS * 130, n_paths=200,
                   seed=9, Ts=TS, dt=dt, save_every=every * TS, progress=False, step=StepControl(max_level=0))
    assert res.success
    t = res.ds.time.values
    sel = t >= 0.2  # 7 relaxation times of burn-in from the deterministic start
    e = res.ds.x.values[:, sel] - res.ds.x_star.values[sel]
    n = e.shape[0]
    X = (e - e.mean(axis=0)) * math.sqrt(n / (n - 1))  # the deterministic sawtooth of the hold drops out
    law = _zoh_law()
    P = law.P
    c = law.autocorrelation(every * np.arange(X.shape[1])) * OSC.var_x
    _check_x(X, 0.0, c, (1, 3, 10))
    V = res.ds.v.values[:, sel]
    V = (V - V.mean(axis=0)) * math.sqrt(n / (n - 1))
    vv, se = _var_v(V)
    assert abs(vv - P[1, 1]) < NSE * se and se < 0.02
