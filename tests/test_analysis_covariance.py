"""Stationary covariance and the periodic steady state (against closed forms and Radau)."""

import math

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from nanofb import PRESETS  # noqa: E402
from nanofb.analysis import periodic_matrix, periodic_response, stationary_covariance  # noqa: E402
from nanofb.analysis._statespace import ORDER, design_values  # noqa: E402
from nanofb.symbolic import error_system  # noqa: E402


def test_stationary_covariance_and_paper_closed_forms():
    d = PRESETS["paper-feedback"]
    v = d.values()
    res = stationary_covariance(d)
    assert res.method == "lyap"
    paper_Vx = v["D_xi"] * v["v_star"] / (2 * v["F_f1"] * (v["k_c"] + v["k_x"]))
    assert res.paper["V_x"] == pytest.approx(paper_Vx, rel=1e-14)
    assert res.V_x == pytest.approx(res.paper["V_x"], rel=1e-9)   # k_I m v*/(F_f1 (k_c + k_x)) = 2.5e-11
    paper_Vv = v["D_xi"] * v["v_star"] / (2 * v["F_f1"] * v["m"])
    assert res.sigma_v == pytest.approx(math.sqrt(paper_Vv), rel=1e-9)
    h = res.plot()
    assert set(h.lines) == {"lyap", "paper"}


def test_unstable_frozen_system_has_no_covariance():
    with pytest.raises(ValueError, match="not asymptotically stable"):
        stationary_covariance(PRESETS["paper-uncertain"], theta=0.0)   # W_x < 0 at theta = 0


def test_nominal_periodic_state_is_the_stationary_one():
    d = PRESETS["paper-feedback"]
    per = periodic_response(d, n_sub=64)
    P = stationary_covariance(d).P
    assert np.all(per.mean == 0.0)
    for k in (0, 17, 64):
        assert per.P[k, 0, 0] == pytest.approx(P[0, 0], rel=1e-8)
        assert per.P[k, 1, 1] == pytest.approx(P[1, 1], rel=1e-8)


def radau_forced(design, x0_phys, t_eval):
    """Integrate dX/dt = A(t) X + w0(t) (scaled, stiff) with Radau from the periodic initial state."""
    A_fun, P, s = periodic_matrix(design)
    es = error_system(True)
    idx = list(ORDER)

    def w(t):
        th = 2 * math.pi * t / P
        return (es.w0_numeric(design_values(design, theta=th)) / s)[idx]

    z0 = (x0_phys / s)[idx]
    sol = solve_ivp(lambda t, z: A_fun(np.array([t]))[0] @ z + w(t), (0, P), z0, method="Radau",
                    rtol=1e-9, atol=1e-11, t_eval=t_eval, jac=lambda t, z: A_fun(np.array([t]))[0])
    inv = np.argsort(idx)
    return sol.y.T[:, inv] * s


def test_periodic_mean_against_radau_and_its_order():
    """Radau from the computed periodic state stays on the computed orbit; the gap shrinks as h**2."""
    d = PRESETS["paper-uncertain"]
    gaps = []
    ns = (128, 256, 512)
    for n in ns:
        r = periodic_response(d, n_sub=n)
        ref = radau_forced(d, r.mean[0], r.t[:: n // 8])
        gaps.append(np.abs(ref[:, 0] - r.mean[:: n // 8, 0]).max())
    slope = -np.polyfit(np.log(ns), np.log(gaps), 1)[0]
    assert abs(slope - 2) < 0.3
    assert gaps[-1] < 1e-4 * np.abs(r.mean[:, 0]).max()  # measured 4e-5 at 512 sub-intervals
    # the orbit is periodic: Radau returns to the start (the slow multipliers are < 1, so errors would show)
    assert ref[-1, 0] == pytest.approx(ref[0, 0], rel=1e-4)


def test_integral_action_removes_only_the_constant_part():
    d = PRESETS["paper-uncertain"]
    r = periodic_response(d, n_sub=512)
    # exact periodic orbit: the mean of dx + dxhat over a period is zero (q is periodic)
    assert abs(r.dc_error) < 1e-4 * r.rms_error
    assert r.rms_error > 1e-3 and r.peak_to_peak > 2 * r.rms_error  # the periodic part stays
    h = r.plot()
    assert {"mean", "band", "dc"} <= set(h.lines)


def test_periodic_covariance_returns_after_one_period_under_radau():
    d = PRESETS["paper-uncertain"]
    r = periodic_response(d, n_sub=256)
    A_fun, P, s = periodic_matrix(d)
    idx = list(ORDER)
    es = error_system(True)
    G = (es.G_numeric(d.values()) / s)[idx]
    GG = np.outer(G, G)
    P0 = (r.P[0] / np.outer(s, s))[np.ix_(idx, idx)]

    def rhs(t, y):
        A = A_fun(np.array([t]))[0]
        X = y.reshape(4, 4)
        return (A @ X + X @ A.T + GG).ravel()

    def jac(t, y):
        A = A_fun(np.array([t]))[0]
        return np.kron(A, np.eye(4)) + np.kron(np.eye(4), A)

    sol = solve_ivp(rhs, (0, P), P0.ravel(), method="Radau", rtol=1e-9, atol=1e-14, jac=jac)
    X = sol.y[:, -1].reshape(4, 4)
    i = idx.index(0)  # dx in the scaled order
    assert X[i, i] == pytest.approx(P0[i, i], rel=1e-4)
    assert r.sigma_x.max() > stationary_covariance(PRESETS["paper-feedback"]).sigma_x
