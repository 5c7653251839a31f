"""``simulate(controller=<discrete control.StateSpace>)``: a user's linear controller runs compiled.

Reference: the built-in controllers whose law is linear (``direct`` and ``paper`` without the
feed-forward; ``kalman`` on a lattice of amplitude 0), exported as their linear part
(:func:`nanofb.export.load_statespace`, with the initial state and command), simulated with the
same seed. Both runs integrate the same Brownian path; the controllers differ only in the order
of their floating-point operations (matrix rows against scalar formulas), and the loop is stable,
so the trajectories agree to rounding amplified by the loop: bound 1e-12 relative (1e-13 nm floor);
measured: at most 5.4e-15 relative in u (paper), 1.2e-15 nm in x (kalman).
"""

import json
from dataclasses import replace

import control
import numpy as np
import pytest

from nanofb import PRESETS, DesignError
from nanofb.export import controller_document, load_statespace
from nanofb.sim import controller_factory, simulate, statespace_controller

WN = replace(PRESETS["weak-noise"], initial=replace(PRESETS["weak-noise"].initial, dxhat0=0.2))
FLAT = replace(WN, plant=replace(WN.plant, F_f2=0.0), name="flat")


def _linear(tmp_path, design, entry):
    path = tmp_path / "ctrl.json"
    path.write_text(json.dumps(controller_document(design, controller=entry)))
    return load_statespace(path, initial=True)


@pytest.mark.parametrize("design, name, options", [
    (WN, "direct", {"feedforward": False}),
    (WN, "direct", {"feedforward": False, "tau": 5e-3}),
    (WN, "paper", {"feedforward": False}),
    (FLAT, "kalman", {}),
])
def test_statespace_equals_the_builtin(tmp_path, design, name, options):
    entry = controller_factory(name, **options)
    sys_, x0, u0 = _linear(tmp_path, design, entry)
    kw = dict(t_end=0.25, n_paths=2, seed=7, progress=False)
    ref = simulate(design, controller=entry, **kw)
    mine = simulate(design, controller=statespace_controller(sys_, x0=x0, u0=u0), **kw)
    assert ref.success and mine.success
    assert mine.ds.attrs["controller_impl"] == "compiled"
    for field in ("u", "x"):
        a, b = mine.ds[field].values, ref.ds[field].values
        assert np.all(np.abs(a - b) <= 1e-12 * np.abs(b) + 1e-13), (field, float(np.abs(a - b).max()))


def test_plain_statespace_runs_with_zero_initial_state():
    # a proportional controller on the position reading: u = x* + (F_mean - k_x (y - x*)) / k_c with
    # y = u_prev - F_m/k_c, written by hand as a one-state system (state u_prev)
    p, c = WN.plant, WN.controller
    F_mean = p.F_f0 + p.F_f1 * np.log(WN.motion.v_star / p.v_1)
    g = c.k_x / p.k_c
    # u_k = -g u_prev + (g/k_c) F + (1 + g) x* + F_mean/k_c: the constant as a second state 'one'
    A = np.array([[-g, F_mean / p.k_c], [0.0, 1.0]])
    B = np.array([[g / p.k_c, 1.0 + g], [0.0, 0.0]])
    C = np.array([[-g, F_mean / p.k_c]])
    D = np.array([[g / p.k_c, 1.0 + g]])
    sys_ = control.ss(A, B, C, D, WN.controller.sample_period)
    res = simulate(WN, controller=sys_, t_end=0.05, n_paths=1, seed=1, progress=False)
    assert res.ds.attrs["controller"] == "statespace(n=2)"
    assert res.ds["u"].values[0, 0] == 0.0  # zero state: u_0 = 0 (then the one-state is 0: no offset)
    assert np.isnan(res.ds["xhat"].values[0, 1])


@pytest.mark.parametrize("make, match", [
    (lambda Ts: control.ss([[0.5]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]]), "discrete"),
    (lambda Ts: control.ss([[0.5]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]], 2 * Ts), "must equal the sample"),
    (lambda Ts: control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], Ts), "2 inputs"),
    (lambda Ts: control.ss([[0.5]], [[1.0, 0.0]], [[1.0], [2.0]], [[0.0, 0.0], [0.0, 0.0]], Ts), "1 output"),
    (lambda Ts: control.ss([[np.nan]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]], Ts), "non-finite"),
    (lambda Ts: control.tf([1.0], [1.0, 0.5], Ts), "convert it to a discrete StateSpace"),
])
def test_bad_statespace_is_a_one_line_error(make, match):
    Ts = WN.controller.sample_period
    with pytest.raises(DesignError, match=match) as err:
        simulate(WN, controller=make(Ts), t_end=0.01, n_paths=1, progress=False)
    assert "\n" not in str(err.value) and str(err.value).startswith("controller: ")


def test_bad_initial_state_or_command():
    sys_ = control.ss([[0.5]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]], 1e-3)
    with pytest.raises(DesignError, match="x0 of the StateSpace controller must be 1 finite"):
        statespace_controller(sys_, x0=[1.0, 2.0])
    with pytest.raises(DesignError, match="u0 of the StateSpace controller must be a finite"):
        statespace_controller(sys_, u0=float("inf"))


def test_statespace_controller_pickles_for_dask_chunks():
    import pickle

    sys_ = control.ss([[0.5]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]], WN.controller.sample_period)
    cc = pickle.loads(pickle.dumps(statespace_controller(sys_, x0=[2.0], u0=1.5)))
    params, n_state = cc.make(WN, Ts=WN.controller.sample_period)
    assert n_state == 2 and params[2] == 1.5 and params[-1] == 2.0
