"""Linear validation of the simulator against the exact stationary covariance.

Linear friction (the paper's law linearized at v*), no lattice force, the
``ideal`` estimator and weak noise make the closed loop a linear SDE in
``(e, w, q) = (x - x*, v - v*, int e dt)``:

    de = w dt,  m dw = [-(k_c + k_x) e - k_I q - (F_f1/v*) w] dt + sqrt(D_xi) dW,  dq = e dt.

Its stationary covariance solves ``A P + P A^T + Q = 0``. In raw units the
matrix mixes 1 and 1e11 (trap 3), so the test solves it on the scaled state
``(e/L0, w/W0, q/(L0 T0))`` in the time unit ``T0`` and checks the scaled
solution against an independent high-precision solve of the same linear
equations (mpmath). The sampled-data controller (zero-order hold at
``Ts = 1e-4 s``) differs from the continuous loop by ``O(Ts * rate) ~ 1e-3``
relative, below the statistical tolerances used.
"""

from dataclasses import replace

import mpmath as mp
import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from nanofb import PRESETS
from nanofb.sim import simulate

K_I = 27.0  # places the overdamped closed-loop poles at a double root -9 1/s
T_END, WINDOW, N_PATHS, TS = 3.0, (1.0, 3.0), 200, 1e-4


def _design():
    d = PRESETS["weak-noise"]
    return replace(d, plant=replace(d.plant, F_f2=0.0, D_eta=0.0)).with_gains(k_I=K_I)


def _lyapunov_reference(d):
    p, c = d.plant, d.controller
    m, D = p.m, p.D_xi
    cf = p.F_f1 / d.motion.v_star
    K = p.k_c + c.k_x
    L0 = np.sqrt(D / (2 * cf * K))
    W0 = np.sqrt(D / (2 * m * cf))
    T0 = cf / K
    A = np.array([[0.0, 1.0, 0.0], [-K / m, -cf / m, -c.k_I / m], [1.0, 0.0, 0.0]])
    Q = np.diag([0.0, D / m**2, 0.0])
    S = np.diag([L0, W0, L0 * T0])
    Si = np.diag(1.0 / np.diag(S))
    As = T0 * Si @ A @ S
    Qs = T0 * Si @ Q @ Si
    Ps = solve_continuous_lyapunov(As, -Qs)
    # independent check of the scaled solve: Kronecker form in 50 digits
    mp.mp.dps = 50
    n = 3
    Am = mp.matrix(As.tolist())
    M = mp.zeros(n * n, n * n)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                M[i * n + j, k * n + j] += Am[i, k]
                M[i * n + j, i * n + k] += Am[j, k]
    rhs = mp.matrix([-Qs[i, j] for i in range(n) for j in range(n)])
    sol = mp.lu_solve(M, rhs)
    Pm = np.array([[float(sol[i * n + j]) for j in range(n)] for i in range(n)])
    np.testing.assert_allclose(Ps, Pm, rtol=1e-9, atol=1e-12)
    P = S @ Ps @ S
    assert np.all(np.linalg.eigvalsh(P / np.outer(np.sqrt(np.diag(P)), np.sqrt(np.diag(P)))) > 0)
    return P


@pytest.fixture(scope="module")
def design():
    return _design()


@pytest.fixture(scope="module")
def reference(design):
    return _lyapunov_reference(design)


@pytest.fixture(scope="module")
def run(design):
    return simulate(design, controller="ideal", t_end=T_END, n_paths=N_PATHS, seed=11, friction="linear",
                    Ts=TS, dt=TS, progress=False)


def test_reference_is_well_conditioned(reference, design):
    # the reduced overdamped system gives V_x to O(m k / c^2) ~ 1e-7: a sanity check of the scaling
    p, c = design.plant, design.controller
    cf = p.F_f1 / design.motion.v_star
    K = p.k_c + c.k_x
    # overdamped (e, q): c de = -(K e + kI q) dt + s dW -> V_e = D (1/(2 c K)) * K/(K + ...) solved exactly:
    A2 = np.array([[-K / cf, -c.k_I / cf], [1.0, 0.0]])
    P2 = solve_continuous_lyapunov(A2, -np.diag([p.D_xi / cf**2, 0.0]))
    assert reference[0, 0] == pytest.approx(P2[0, 0], rel=1e-5)
    assert reference[1, 1] == pytest.approx(p.D_xi / (2 * p.m * cf), rel=1e-5)


def test_stationary_mean_and_variance_match_lyapunov(run, reference):
    assert run.success
    st = run.stationary(WINDOW)
    # zero stationary mean within 4 standard errors
    assert abs(st["mean_error_nm"]) < 4 * st["mean_error_se_nm"]
    # variance of x within 4 standard errors (plus 2e-3 relative for the zero-order hold)
    assert abs(st["var_x_nm2"] - reference[0, 0]) < 4 * st["var_x_se_nm2"] + 2e-3 * reference[0, 0]
    assert st["var_x_se_nm2"] < 0.05 * reference[0, 0]  # the test can fail: tolerance is a few percent


def test_instantaneous_velocity_variance(run, reference):
    # the exponential scheme samples the velocity exactly in law, although dt = 6.7e5 m v*/F_f1
    t = run.ds.time.values
    sel = (t >= WINDOW[0]) & (t <= WINDOW[1])
    v = run.ds.v.values[:, sel]
    w = v - v.mean(axis=0)
    per_path = (w**2).mean(axis=1) * N_PATHS / (N_PATHS - 1)
    vv, se = per_path.mean(), per_path.std(ddof=1) / np.sqrt(N_PATHS)
    assert abs(vv - reference[1, 1]) < 4 * se
    # covariance of x and v: ~0 in the stiff limit, as the reference says
    assert abs(reference[0, 1]) < 1e-3 * np.sqrt(reference[0, 0] * reference[1, 1])
