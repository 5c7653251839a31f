"""Pole map against hand-typed characteristic polynomials (Vieta), nominal and uncertain."""

import math
from dataclasses import replace

import numpy as np
import pytest

from nanofb import PRESETS, Uncertainty
from nanofb.tuning import pole_map
from nanofb.tuning._view import PoleView


def _vieta(roots, coeffs, rtol):
    """Monic cubic ``s^3 + c2 s^2 + c1 s + c0`` against its roots."""
    c2, c1, c0 = coeffs
    r1, r2, r3 = roots
    assert np.isclose(-(r1 + r2 + r3), c2, rtol=rtol, atol=0)
    assert np.isclose(r1 * r2 + r1 * r3 + r2 * r3, c1, rtol=rtol, atol=0)
    assert np.isclose(-(r1 * r2 * r3), c0, rtol=rtol, atol=0)


def _split_gamma(poles, gamma):
    """Remove the filter pole ``-gamma`` (the char. polynomial has the factor ``s + gamma``)."""
    i = int(np.argmin(np.abs(poles + gamma)))
    assert abs(poles[i] + gamma) <= 1e-9 * max(gamma, 1.0)
    return np.delete(poles, i)


def _nominal_cubic(d):
    p, c, v = d.plant, d.controller, d.motion.v_star
    # (s + gamma)(s^3 + F_f1/(m v*) s^2 + (k_c + k_x)/m s + k_I/m), typed from the paper's appendix (with 1/m)
    return (p.F_f1 / (p.m * v), (p.k_c + c.k_x) / p.m, c.k_I / p.m)


def test_paper_poles_span_eleven_decades_and_match_the_closed_form():
    d = PRESETS["paper-feedback"]
    pm = pole_map(d)
    assert pm.frozen is None and pm.stable
    assert pm.nominal.real.min() < -1e9 and abs(pm.slowest.real) < 1.0
    _vieta(_split_gamma(pm.nominal, d.controller.gamma_ft), _nominal_cubic(d), rtol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_random_designs_match_the_closed_form(seed):
    rng = np.random.default_rng(seed)
    d = PRESETS["paper-feedback"]
    plant = replace(d.plant, m=10 ** rng.uniform(-13, -9), F_f1=rng.uniform(0.2, 3), k_c=rng.uniform(0.1, 5))
    d = replace(d, plant=plant).with_gains(
        k_x=10 ** rng.uniform(-1, 3), k_I=10 ** rng.uniform(-2, 6), gamma_ft=10 ** rng.uniform(-2, 2))
    pm = pole_map(d)
    _vieta(_split_gamma(pm.nominal, d.controller.gamma_ft), _nominal_cubic(d), rtol=1e-8)


def test_stability_flips_at_the_nominal_routh_bound():
    d = PRESETS["paper-feedback"]
    p, c, v = d.plant, d.controller, d.motion.v_star
    bound = p.F_f1 * (p.k_c + c.k_x) / (p.m * v)
    assert pole_map(d.with_gains(k_I=0.99 * bound)).stable
    unstable = pole_map(d.with_gains(k_I=1.01 * bound))
    assert not unstable.stable and unstable.max_real > 0


def test_uncertain_frozen_poles_match_the_hand_derived_dv_row():
    """Frozen-time cubic from the dv row of the perturbed linearization (kappa terms and phase kept)."""
    unc = Uncertainty(Dk_c=0.1, DF_f1=-0.1, DF_f2=0.5, Da=0.004, Dphi=0.3)
    d = replace(PRESETS["paper-feedback"], uncertainty=unc).with_gains(k_x=60.0, k_I=5.0)
    pm = pole_map(d, n_theta=12)
    assert pm.frozen.shape == (12, 4) and pm.theta.shape == (12,)
    p, c, v = d.plant, d.controller, d.motion.v_star
    tp = d.true_plant()
    kappa = tp.k_c / p.k_c
    for theta, poles in zip(pm.theta, pm.frozen, strict=True):
        theta_p = theta + unc.Dphi
        # m dv' = -W dx - F_f1'/v* dv + ... - kappa k_I q ;  q' = dx + dxhat ;  dxhat' = -gamma dxhat
        W = (tp.k_c + kappa * c.k_x - kappa * p.F_f2 * 2 * math.pi / p.a * math.cos(theta)
             + tp.F_f2 * 2 * math.pi / tp.a * math.cos(theta_p))
        cubic = (tp.F_f1 / (p.m * v), W / p.m, kappa * c.k_I / p.m)
        _vieta(_split_gamma(poles, c.gamma_ft), cubic, rtol=1e-8)
    # the nominal poles are those of the nominal system whatever the uncertainty
    _vieta(_split_gamma(pm.nominal, c.gamma_ft), _nominal_cubic(d), rtol=1e-9)


def test_paper_uncertainty_destabilizes_some_frozen_phase():
    """The paper's box fails its own Bounds of the uncertainties; a frozen phase has a positive pole."""
    pm = pole_map(PRESETS["paper-uncertain"], n_theta=48)
    assert pm.nominal.real.max() < 0
    assert pm.frozen.real.max() > 0 and not pm.stable


def test_plot_handle_and_input_checks():
    h = pole_map(PRESETS["paper-uncertain"], n_theta=8).plot()
    assert set(h.lines) == {"nominal", "frozen", "axis", "title"}
    assert h.axes.get_xscale() == "symlog"
    x, _ = h.lines["nominal"][0].get_data()
    assert np.allclose(np.sort(x), np.sort(pole_map(PRESETS["paper-uncertain"]).nominal.real))
    import matplotlib.pyplot as plt

    plt.close(h.figure)
    with pytest.raises(ValueError):
        pole_map(PRESETS["paper-feedback"], n_theta=0)
    with pytest.raises(TypeError):
        pole_map("paper-feedback")
    with pytest.raises(TypeError):
        pole_map(PRESETS["paper-feedback"], 12)


def test_pole_view_blits_equal_a_full_redraw_and_redraws_when_poles_leave_the_axes():
    from io import BytesIO

    from matplotlib.image import imread

    d = PRESETS["paper-uncertain"]
    view = PoleView()
    first = view.update(pole_map(d, n_theta=8))
    moved = pole_map(d.with_gains(k_x=20.0), n_theta=8)
    png = view.update(moved)
    assert (view.redraws, view.blits) == (1, 1)
    fresh = PoleView()
    fresh.update(pole_map(d, n_theta=8))  # same axes as `view`
    a, b = imread(BytesIO(png)), imread(BytesIO(fresh.update(moved)))
    assert np.array_equal(a, b) and not np.array_equal(a, imread(BytesIO(first)))
    # a slow pole decades below the axes forces a redraw with a wider span
    lo = view.span[0]
    view.update(pole_map(d.with_gains(k_I=1e-9), n_theta=8))
    assert view.redraws == 2 and view.span[0] < lo
    # dropping the uncertainty changes the layers: redraw
    view.update(pole_map(d.nominal()))
    assert view.redraws == 3
