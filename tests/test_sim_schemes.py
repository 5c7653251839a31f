"""Measured facts about the comparison schemes at steps far above the velocity relaxation time.

Linear friction, weak noise, F_f2 = 0: the exact stationary variances are
``V_v = D_xi/(2 m F_f1/v*)`` and (overdamped, ideal feedback) the position
variance of the exponential run, which ``test_sim_linear.py`` checks against
the Lyapunov solution.
"""

from dataclasses import replace

import numpy as np

from nanofb import PRESETS
from nanofb.sim import StepControl, simulate

D = PRESETS["weak-noise"]
D = replace(D, plant=replace(D.plant, F_f2=0.0, D_eta=0.0)).with_gains(k_I=27.0)
KW = dict(controller="ideal", friction="linear", t_end=1.0, n_paths=40, seed=8, Ts=1e-4, dt=1e-4,
          progress=False, step=StepControl(max_level=0))


def _vv_exact():
    p = D.plant
    return p.D_xi / (2 * p.m * p.F_f1 / D.motion.v_star)


def test_euler_maruyama_is_unstable_at_large_steps():
    gamma_h = KW["dt"] * D.plant.F_f1 / (D.motion.v_star * D.plant.m)
    assert gamma_h > 1e5
    res = simulate(D, scheme="euler", **KW)
    assert set(res.ds.status.values) <= {"diverged", "non-finite"} and res.n_ok == 0
    assert np.all(res.ds.failure_time.values < 1e-3)


def test_implicit_euler_keeps_positions_but_wipes_the_velocity_variance():
    ex = simulate(D, scheme="exponential", **KW)
    im = simulate(D, scheme="implicit", **KW)
    assert ex.success and im.success
    sx, si = ex.stationary((0.5, 1.0)), im.stationary((0.5, 1.0))
    assert abs(si["var_x_nm2"] - sx["var_x_nm2"]) < 4 * np.hypot(si["var_x_se_nm2"], sx["var_x_se_nm2"])
    assert sx["sigma_v_nm_per_s"] ** 2 / _vv_exact() > 0.9
    assert si["sigma_v_nm_per_s"] ** 2 / _vv_exact() < 1e-4


def test_overdamped_model_has_no_instantaneous_velocity():
    res = simulate(D, model="overdamped", **KW)
    assert res.success
    st = res.stationary((0.5, 1.0))
    # the returned v is the slaved velocity: its spread is that of the slow force, not the thermal one
    assert st["sigma_v_nm_per_s"] ** 2 < 1e-6 * _vv_exact()
    assert "slaved" in res.ds.attrs["v_meaning"]
