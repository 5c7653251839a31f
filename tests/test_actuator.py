"""The controller's actuator: latency (a delayed zero-order hold) and the DAC's quantization (issue 20).

Against independent references: the delayed hold's input vectors against scipy's ZOH discretization
of the pieces; the sampled loop's eigenvalues against the simulated recurrence of a linear plant;
the DAC's rounding error against ``LSB/sqrt(12)``; the compiled kernel against the Python reference.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import cont2discrete

from nanofb import PRESETS, DesignError, loads_design
from nanofb._design_file import design_to_toml
from nanofb._presets import example_toml
from nanofb.analysis import sampled_loop
from nanofb.estimators._loop_maps import _delayed_hold
from nanofb.sim import simulate
from nanofb.sim._kernel import dac

WEAK = PRESETS["weak-noise"]
#: no noise, no lattice, friction linear (exactly linear loop), k_x = 800 N/m at Ts = 1 ms
LINEAR = replace(WEAK, plant=replace(WEAK.plant, F_f2=0.0, D_xi=0.0, D_eta=0.0),
                 initial=replace(WEAK.initial, x0=1e-6)).with_gains(k_x=800.0)


def _with(design, **actuator):
    return replace(design, controller=replace(design.controller, **actuator))


def test_delayed_hold_matches_scipy_zoh_of_the_pieces():
    """Gamma_1 = ZOH over Ts - d; Gamma_0 = e^{A(Ts-d)} ZOH over d (scipy's cont2discrete, tol 1e-9 rel)."""
    p, vs = WEAK.plant, WEAK.motion.v_star
    Ts, d, c = 1e-3, 3e-4, p.F_f1 / vs
    K = p.k_c + 2 * math.pi * p.F_f2 / p.a  # the lattice's curvature at phase 0
    A = np.array([[0.0, 1.0, 0.0], [-K / p.m, -c / p.m, 0.0], [1.0, 0.0, 0.0]])  # (e, v, int e)
    B = np.array([[0.0], [1.0 / p.m], [0.0]])
    C, D = np.eye(3), np.zeros((3, 1))
    _, G1, *_ = cont2discrete((A, B, C, D), Ts - d, method="zoh")
    _, Gd, *_ = cont2discrete((A, B, C, D), d, method="zoh")
    G0 = expm(A * (Ts - d)) @ Gd
    g1, g0 = _delayed_hold(WEAK, Ts, d, np.array(0.0), np.array(1.0), 1.0)
    for got, want in ((g1, G1[:, 0]), (g0, G0[:, 0])):
        np.testing.assert_allclose(got[[0, 2]], want[[0, 2]], rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_latency_loop_eigenvalues_match_the_simulated_recurrence():
    """Latency Ts/2 turns the real eigenvalue -1.4 into a growing complex pair; the simulated error of
    the exactly linear loop obeys the recurrence of the three slow eigenvalues (rtol 1e-4)."""
    d = _with(LINEAR, latency=5e-4)
    r = sampled_loop(d, estimator="ideal", covariance=False)
    ev = r.eigenvalues[np.argsort(-np.abs(r.eigenvalues))][:3]
    assert np.abs(ev[1:]).max() > 1.0 and abs(ev[1].imag) > 0.5  # unstable pair: the latency did it
    res = simulate(d, controller="ideal", t_end=0.04, n_paths=1, progress=False, save_every=1e-3,
                   friction="linear", dt=1e-4)
    assert res.ds.attrs["latency_applied"] == pytest.approx(5e-4)
    e = (res.ds.x - res.ds.x_star).values[0]
    k = np.arange(5, 36)
    X = np.stack([e[k + 2], e[k + 1], e[k]], axis=1)
    coef, *_ = np.linalg.lstsq(X, e[k + 3], rcond=None)
    want = -np.poly(ev).real[1:]  # z^3 = c2 z^2 + c1 z + c0
    np.testing.assert_allclose(coef, want, rtol=1e-4, atol=1e-4)


def test_dac_rounding_error_is_uniform_lsb():
    """The DAC's error on commands spread over many steps: sigma = LSB/sqrt(12) within 3 standard errors."""
    lsb = 1e4 / 2**12
    u = np.random.default_rng(5).uniform(100.0, 9000.0, 4000)
    err = np.array([dac(ui, lsb, 2.0**12 - 1)[0] - ui for ui in u])
    var, se = err.var(), err.var() * math.sqrt(2.0 * (0.8 / 0.2) / len(u))  # uniform: kurtosis 9/5
    assert abs(var - lsb**2 / 12) < 3 * se
    assert dac(-10.0, lsb, 4095.0) == (0.0, True) and dac(2e4, lsb, 4095.0) == (4095 * lsb, True)


def test_simulated_commands_lie_on_the_dac_grid_and_saturation_stops_the_path():
    """Noise-free ``weak-noise-fast``: the commands sit on the grid of a 1 um, 16-bit DAC; with a range
    below the initial command (11.1 nm: F_f0/k_c and more) the path stops at once, ``saturated``."""
    base = replace(PRESETS["weak-noise-fast"], plant=PRESETS["weak-noise-fast"].plant.noise_free())
    kw = dict(t_end=0.05, n_paths=1, progress=False, dt=5e-6, save_every=5e-4)
    res = simulate(_with(base, dac_bits=16, dac_range=1e3), **kw).ds
    lsb = 1e3 / 2**16
    u = res.u.values[0]
    assert res.status.values[0] == "ok" and np.all(np.isfinite(u))
    np.testing.assert_array_equal(u / lsb, np.round(u / lsb))
    free = simulate(base, **kw).ds.u.values[0]
    assert np.max(np.abs(u - free)) < 0.05  # the loop follows its ideal run to 3 LSB
    top = 11.0
    assert free[0] > top
    low = simulate(_with(base, dac_bits=16, dac_range=top), **kw).ds
    assert low.status.values[0] == "saturated" and low.failure_time.values[0] == 0.0
    assert low.u.values[0, 0] == pytest.approx(top - top / 2**16, rel=1e-12)  # the DAC's top code


@pytest.mark.parametrize("controller", ["direct", "paper"])
def test_kernel_matches_python_reference_with_latency_and_dac(controller):
    """Latency 0.3 Ts and a 14-bit DAC: the compiled controller equals its Python reference bit for bit."""
    d = _with(PRESETS["weak-noise-fast"], latency=1.5e-5, dac_bits=14, dac_range=1e3)
    kw = dict(controller=controller, t_end=2e-3, n_paths=2, seed=3, progress=False, dt=5e-6)
    a = simulate(d, controller_impl="compiled", **kw).ds
    b = simulate(d, controller_impl="python", **kw).ds
    for name in ("x", "v", "u", "xhat", "F_p"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert a.attrs["latency_applied"] == pytest.approx(1.5e-5)


def test_screen_sigma_x_grows_with_quantization_by_the_noise_model():
    """Quantization as white noise of variance LSB^2/12: the predicted variance grows with it, and
    by nothing when LSB -> 0 (a 32-bit DAC equals the ideal actuator to 1e-9)."""
    base = PRESETS["weak-noise-fast"]
    s0 = sampled_loop(base, estimator="direct", n_phases=1, periodic=False).sigma_x
    s32 = sampled_loop(_with(base, dac_bits=32, dac_range=1e3), estimator="direct", n_phases=1,
                       periodic=False).sigma_x
    s8 = sampled_loop(_with(base, dac_bits=8, dac_range=1e3), estimator="direct", n_phases=1,
                      periodic=False).sigma_x
    assert s32 == pytest.approx(s0, rel=1e-9) and s8 > s0


def test_design_file_round_trip_and_bad_input():
    d = _with(PRESETS["weak-noise-fast"], latency=1e-5, dac_bits=16, dac_range=1e4)
    assert loads_design(design_to_toml(d)) == d
    assert loads_design(example_toml(d)) == d
    assert "dac_bits = 16\n" in example_toml(d)
    text = example_toml(PRESETS["weak-noise-fast"])
    bad = {'latency = "60 us"': "must be less than one sample period",
           "dac_bits = 12": "needs dac_range",
           'dac_bits = 12.5\ndac_range = "1 um"': "integer from 1 to 32",
           'dac_range = "1 s"\ndac_bits = 3': "wrong dimension"}
    for line, problem in bad.items():
        with pytest.raises(DesignError, match=problem) as err:
            loads_design(text.replace("[controller]", "[controller]\n" + line), "f.toml")
        assert "\n" not in str(err.value) and "controller." in str(err.value)
