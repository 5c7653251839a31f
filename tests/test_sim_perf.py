"""The friction chord of the exponential scheme (issue 4, performance): closed forms and accuracy.

The default ``exponential`` scheme takes the exact mean of the friction law along the
predicted straight velocity path of a step; ``exponential-bridge`` averages it over the
Brownian bridge of the velocity. Both are checked against independent quadrature, and the
paper-noise statistics against a fine run on the same Brownian path.
"""

import math

import numpy as np
import pytest
from scipy import integrate, stats

from nanofb import PRESETS
from nanofb.sim import StepControl, simulate
from nanofb.sim._friction import FRICTION_LAWS, bridge_mean_log_coulomb, fric, fric_path_mean, phi_sign_log

P = PRESETS["paper-feedback"].plant
VS = PRESETS["paper-feedback"].motion.v_star


def _F(code, v):
    return fric(code, v, P.F_f0, P.F_f1, P.v_1, VS)


@pytest.mark.parametrize("law", ["smooth", "paper", "linear"])
@pytest.mark.parametrize("v, w", [(3.0, 7.0), (5e6, -2e6), (-4e5, 9e5), (2e6, 2e6 * (1 + 1e-4)),
                                  (1e-5, -3e-4)])
def test_path_mean_is_the_mean_along_the_straight_path(law, v, w):
    code = FRICTION_LAWS[law].code
    if law == "paper" and min(v, w) <= 0:
        return
    Fv, cv, c2v = _F(code, v)
    Fw = _F(code, w)[0]
    got = fric_path_mean(code, v, w, Fv, Fw, cv, c2v, P.F_f1, P.v_1, P.F_f0 / P.F_f1)
    pts = [0.0] if v * w < 0 else None
    lo, hi = min(v, w), max(v, w)
    ref = integrate.quad(lambda y: _F(code, y)[0], lo, hi, points=pts, epsabs=0, epsrel=1e-12, limit=200)[0]
    ref /= hi - lo
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-9 * P.F_f1)


@pytest.mark.parametrize("r", [0.0, 0.003, 0.4, 1.0, 2.5, 6.0, 11.99, 12.01, 30.0])
def test_phi_sign_log_against_quadrature(r):
    def g(z):
        return math.copysign(1.0, r + z) * math.log(abs(r + z)) * stats.norm.pdf(z)

    ref = sum(integrate.quad(g, a, b, limit=200, epsabs=1e-12)[0] for a, b in ((-np.inf, -r), (-r, np.inf)))
    assert phi_sign_log(r) == pytest.approx(ref, abs=2e-5)
    assert phi_sign_log(-r) == -phi_sign_log(r)


@pytest.mark.parametrize("v, w", [(4e6, -3e6), (-1e6, 2e5), (6e6, 9e6)])
def test_bridge_mean_against_monte_carlo(v, w):
    S = 5e6
    rng = np.random.default_rng(4)
    n = 400_000
    th = rng.random(n)
    B = v + th * (w - v) + S * np.sqrt(th * (1 - th)) * rng.standard_normal(n)
    f = np.sign(B) * (P.F_f0 + P.F_f1 * np.log(np.abs(B) / P.v_1))
    se = f.std() / math.sqrt(n)
    got = bridge_mean_log_coulomb(v, w, S, P.F_f0, P.F_f1, P.v_1)
    assert abs(got - f.mean()) < 4 * se + 1e-3 * P.F_f1  # 6-node quadrature error ~1e-3 F_f1


def _sigma_x(scheme, dt, *, T=0.0256, n_paths=16, seed=7, h0=8e-6):
    out = 6.4e-5
    r = simulate(PRESETS["paper-feedback"], controller="open-loop", t_end=T, n_paths=n_paths, seed=seed,
                 dt=dt, Ts=out, save_every=out, progress=False, scheme=scheme, step=StepControl(max_level=0),
                 brownian_dt=h0)
    assert r.success
    t = r.ds.time.values
    sel = t >= T / 4
    e = r.ds.x.values[:, sel] - VS * t[None, sel]
    return float(np.sqrt(e.var(axis=0, ddof=1).mean()))


def test_path_mean_removes_the_bias_of_the_trapezoid_chord_at_the_paper_noise():
    # Same Brownian path (root step 8e-6 s) at 8e-6 s and at 5e-7 s: the difference of sigma_x is
    # discretization error (measured: trapezoid +14 %, path mean within 1.2 % for h <= 8e-6 s,
    # bridge +4.7 %); the bounds leave a factor ~2 on each side.
    ref = _sigma_x("exponential", 5e-7)
    schemes = ("exponential", "exponential-trapezoid", "exponential-bridge")
    bias = {s: _sigma_x(s, 8e-6) / ref - 1 for s in schemes}
    assert abs(bias["exponential"]) < 0.03
    assert bias["exponential-trapezoid"] > 0.07
    assert 0.015 < bias["exponential-bridge"] < 0.09
    # the fine runs of the three chords agree (their differences vanish with the step)
    fine = {s: _sigma_x(s, 5e-7) for s in ("exponential-trapezoid", "exponential-bridge")}
    for s in fine.values():
        assert s == pytest.approx(ref, rel=0.015)


@pytest.mark.parametrize("v, w", [(1e-12, 2e-12), (0.0, 1e-13), (-3e-6, 5e-6), (-1e6, 2e6), (2e-5, -7e-5)])
def test_smooth_path_mean_without_cancellation_far_below_v_r(v, w):
    """The smooth-law path mean against the 40-digit antiderivative, down to |v|, |w| << v_r."""
    import mpmath as mpm

    from nanofb.sim._friction import SMOOTH

    F0, F1, v1 = 10.0, 1.0, 1.0
    with mpm.workdps(40):
        vr = 2 * mpm.mpf(v1) * mpm.exp(-mpm.mpf(F0) / F1)

        def G(u):
            u = mpm.mpf(u)
            return u * F1 * mpm.asinh(u / vr) - F1 * mpm.sqrt(u * u + vr * vr)

        exact = float((G(w) - G(v)) / (mpm.mpf(w) - mpm.mpf(v)))
    Fv, cv, c2v = fric(SMOOTH, v, F0, F1, v1, 3.0)
    Fw = fric(SMOOTH, w, F0, F1, v1, 3.0)[0]
    got = fric_path_mean(SMOOTH, v, w, Fv, Fw, cv, c2v, F1, v1, F0 / F1)
    assert got == pytest.approx(exact, rel=1e-12, abs=1e-300)
