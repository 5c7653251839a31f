"""Deterministic open loop (D_xi = D_eta = 0) against a tight-tolerance Radau solution of the same ODE.

Both integrate ``m v' = k_c (v* t - x) - F_f1 asinh(v/v_r) - F_f2 sin(2 pi x/a)``
(the ``smooth`` law, equal to the paper's within 2e-10 nN for v >= v*).
Stick-slip (F_f2 = 15 nN) starts at a lattice node 22 nm behind the stage,
so that the first slip comes after 0.13 s instead of 7.5 s; smooth sliding
(F_f2 = 0.25 nN) starts at the steady pushing force. Outputs every 0.1 ms.
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nanofb import PRESETS, Initial
from nanofb.sim import StepControl, simulate

DT_OUT = 1e-4


def _case(F2, x0, T):
    d = PRESETS["paper-open-loop-stickslip"]
    p = replace(d.plant, F_f2=F2, D_xi=0.0, D_eta=0.0)
    vr = 2 * p.v_1 * np.exp(-p.F_f0 / p.F_f1)
    lat = p.F_f2 * np.sin(2 * np.pi * x0 / p.a)
    v0 = float(vr * np.sinh((-x0 - lat) / p.F_f1))  # slaved velocity of the initial force
    d = replace(d, plant=p, initial=Initial(x0=x0, v0=v0))
    vs = d.motion.v_star

    def rhs(t, y):
        x, v = y
        force = p.k_c * (vs * t - x) - p.F_f1 * np.arcsinh(v / vr) - p.F_f2 * np.sin(2 * np.pi * x / p.a)
        return [v, force / p.m]

    def jac(t, y):
        x, v = y
        return [[0.0, 1.0], [(-p.k_c - p.F_f2 * 2 * np.pi / p.a * np.cos(2 * np.pi * x / p.a)) / p.m,
                             -p.F_f1 / np.sqrt(v * v + vr * vr) / p.m]]

    t = np.linspace(0.0, T, int(round(T / DT_OUT)) + 1)
    sol = solve_ivp(rhs, (0.0, T), [x0, v0], method="Radau", rtol=1e-9, atol=[1e-12, 1e-9], jac=jac, t_eval=t)
    assert sol.success
    return d, t, sol.y[0], vs * t - sol.y[0]


def _slips(F):
    """Output intervals in which the pushing force drops by more than 0.1 nN."""
    return np.where(np.diff(F) < -0.1)[0]


def _metrics(res, t, x_ref, F_ref):
    x = res.ds.x.values[0]
    F = res.ds.F_p.values[0]
    h = len(t) // 2
    v_mean = (x[-1] - x[h]) / (t[-1] - t[h])
    v_ref = (x_ref[-1] - x_ref[h]) / (t[-1] - t[h])
    return {
        "v_rel": abs(v_mean / v_ref - 1),
        "dFmax": abs(F.max() - F_ref.max()),
        "dFmin": abs(F[h:].min() - F_ref[h:].min()),
        "slips": _slips(F),
        "slips_ref": _slips(F_ref),
    }


@pytest.fixture(scope="module")
def stickslip():
    return _case(15.0, -22.0, 0.3)


def test_stick_slip_tight_tolerance(stickslip):
    d, t, x_ref, F_ref = stickslip
    step = StepControl(tol_x=3e-4, tol_v=6e-4)
    res = simulate(d, controller="open-loop", t_end=t[-1], n_paths=1, Ts=DT_OUT, save_every=DT_OUT,
                   progress=False, step=step)
    m = _metrics(res, t, x_ref, F_ref)
    assert len(m["slips_ref"]) >= 6  # the window holds the big first slip and the periodic ones
    assert len(m["slips"]) == len(m["slips_ref"])
    assert np.all(np.abs(m["slips"] - m["slips_ref"]) <= 1)  # slip times within one output interval
    assert m["v_rel"] < 1e-5
    assert m["dFmax"] < 1e-5 and m["dFmin"] < 1e-5  # nN


def test_stick_slip_default_tolerance(stickslip):
    d, t, x_ref, F_ref = stickslip
    res = simulate(d, controller="open-loop", t_end=t[-1], n_paths=1, Ts=DT_OUT, save_every=DT_OUT,
                   progress=False)
    m = _metrics(res, t, x_ref, F_ref)
    assert m["v_rel"] < 1e-4
    assert m["dFmax"] < 1e-3 and m["dFmin"] < 1e-3
    assert abs(m["slips"][0] - m["slips_ref"][0]) <= 1  # the first (big) slip


def test_smooth_sliding():
    d, t, x_ref, F_ref = _case(0.25, -11.0986, 0.5)
    res = simulate(d, controller="open-loop", t_end=t[-1], n_paths=1, Ts=DT_OUT, save_every=DT_OUT,
                   progress=False)
    m = _metrics(res, t, x_ref, F_ref)
    assert len(m["slips_ref"]) == 0 and len(m["slips"]) == 0
    assert m["v_rel"] < 1e-7
    assert m["dFmax"] < 1e-7 and m["dFmin"] < 1e-7
    np.testing.assert_allclose(res.ds.x.values[0], x_ref, atol=1e-7)
