"""Short noise-free run against the linear closed loop (Radau), with first-order convergence in Ts."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nanofb import PRESETS, DesignError
from nanofb.tuning import deterministic, noisy_ensemble, short_sim


def _linear_design():
    """Lattice force off: with the ideal estimator and linear friction the loop is exactly linear."""
    d = PRESETS["paper-feedback"]
    return replace(d, plant=replace(d.plant, F_f2=0.0)).with_gains(k_x=3.0, k_I=20.0)


def _radau_error(design, offset, t):
    """Linear error dynamics (dx, dv, q) with xhat = x, typed from the model, by tight Radau."""
    p, c, v = design.plant, design.controller, design.motion.v_star
    A = np.array([[0.0, 1.0, 0.0],
                  [-(p.k_c + c.k_x) / p.m, -p.F_f1 / (p.m * v), -c.k_I / p.m],
                  [1.0, 0.0, 0.0]])
    sol = solve_ivp(lambda _, y: A @ y, (0.0, t[-1]), [offset, 0.0, 0.0], method="Radau", t_eval=t,
                    jac=A, rtol=1e-10, atol=1e-14)
    assert sol.success
    return sol.y[0]


def test_deterministic_removes_noise_and_shifts_start():
    d = deterministic(PRESETS["paper-uncertain"], offset=0.03)
    assert d.plant.D_xi == 0.0 and d.plant.D_eta == 0.0
    assert d.initial.x0 == PRESETS["paper-uncertain"].initial.x0 + 0.03
    assert d.uncertainty == PRESETS["paper-uncertain"].uncertainty


def test_tracking_error_converges_to_linear_theory_at_first_order_in_Ts():
    """Zero-order hold delays the loop by Ts/2: the deviation from continuous time is O(Ts)."""
    d, off = _linear_design(), 0.05
    errs = []
    for Ts in (1e-3, 5e-4):
        run = short_sim(d, t_end=0.5, controller="ideal", friction="linear", offset=off, Ts=Ts)
        assert run.ok and run.error[0] == pytest.approx(off, abs=1e-15)
        errs.append(np.max(np.abs(run.error - _radau_error(d, off, run.time))) / off)
    assert errs[0] < 0.02
    order = np.log2(errs[0] / errs[1])
    assert 0.8 < order < 1.2, (errs, order)


def test_the_run_uses_the_tuned_gains():
    """A different k_x gives a different transient, matching its own linear prediction."""
    d, off = _linear_design(), 0.05
    stiff = d.with_gains(k_x=30.0)
    run = short_sim(stiff, t_end=0.3, controller="ideal", friction="linear", offset=off, Ts=2.5e-4)
    lin = _radau_error(stiff, off, run.time)
    assert np.max(np.abs(run.error - lin)) / off < 0.01
    other = _radau_error(d, off, run.time)
    assert np.max(np.abs(run.error - other)) / off > 0.1


def test_runs_are_deterministic_and_plot():
    d = PRESETS["paper-uncertain"]
    a = short_sim(d, t_end=0.2)
    b = short_sim(d, t_end=0.2)
    assert np.array_equal(a.error, b.error) and a.offset == d.plant.a / 4
    assert a.controller == d.controller.estimator == "paper" and a.status == "ok"  # the design's own
    h = a.plot()
    x, y = h.lines["error"][0].get_data()
    assert np.array_equal(y, a.error)
    import matplotlib.pyplot as plt

    plt.close(h.figure)


def test_bad_settings_are_design_errors():
    with pytest.raises(DesignError):
        short_sim(PRESETS["paper-feedback"], t_end=0.2, controller="nope")
    with pytest.raises(DesignError):
        short_sim(PRESETS["paper-feedback"], offset=float("nan"))
    with pytest.raises(TypeError):
        short_sim(PRESETS["paper-feedback"], 0.2)


def test_noisy_ensemble_is_seeded():
    d = PRESETS["weak-noise"]
    a = noisy_ensemble(d, n_paths=3, t_end=0.05, seed=4, progress=False)
    b = noisy_ensemble(d, n_paths=3, t_end=0.05, seed=4, progress=False)
    c = noisy_ensemble(d, n_paths=3, t_end=0.05, seed=5, progress=False)
    assert a.ds.sizes["path"] == 3
    assert np.array_equal(a.ds["x"].values, b.ds["x"].values)
    assert not np.array_equal(a.ds["x"].values, c.ds["x"].values)
