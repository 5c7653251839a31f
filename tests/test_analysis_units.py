"""Analysis functions take pint quantities and convert them (issue 21: ``Q_(1000, "mN/m")`` was 1000 N/m)."""

from __future__ import annotations

import numpy as np
import pint
import pytest

from nanofb import PRESETS, DesignError
from nanofb.analysis import stability_region

UREG = pint.UnitRegistry()
Q_ = UREG.Quantity
FEEDBACK = PRESETS["paper-feedback"]


def test_stability_region_converts_quantities_like_numbers_in_si():
    kw = dict(mc_samples=0, robust=False)
    k_I, T = np.linspace(0.0, 5.0, 5), np.linspace(0.01, 0.1, 4)
    with_units = stability_region(FEEDBACK, k_x=Q_(1000, "mN/m"), k_I=Q_(k_I * 1e3, "mN/(m*s)"),
                                  T=Q_(T * 1e3, "ms"), **kw)
    plain = stability_region(FEEDBACK, k_x=1.0, k_I=k_I, T=T, **kw)
    np.testing.assert_allclose(with_units.x, plain.x, rtol=1e-15)
    np.testing.assert_allclose(with_units.y, plain.y, rtol=1e-15)
    assert with_units.design.controller.k_x == pytest.approx(1.0, rel=1e-15)  # 1000 mN/m = 1 N/m
    np.testing.assert_array_equal(with_units.hurwitz_stable, plain.hurwitz_stable)


def test_stability_region_refuses_a_wrong_dimension():
    with pytest.raises(DesignError, match=r"k_x: wrong dimension: 1 nm"):
        stability_region(FEEDBACK, k_x=Q_(1, "nm"), k_I=np.linspace(0, 5, 5), T=np.linspace(0.01, 0.1, 4))


def test_region_legend_stays_inside_a_user_axes():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = stability_region(FEEDBACK, k_x=np.linspace(0.0, 10.0, 6), k_I=np.linspace(0.0, 5.0, 5), mc_samples=0,
                         robust=False)
    fig, ax = plt.subplots(figsize=(6, 4))
    r.plot(ax=ax)
    fig.canvas.draw()
    box, leg = fig.bbox, ax.get_legend().get_window_extent()
    assert box.x0 - 0.5 <= leg.x0 and leg.x1 <= box.x1 + 0.5
    assert box.y0 - 0.5 <= leg.y0 and leg.y1 <= box.y1 + 0.5
    plt.close(fig)


def test_sampled_region_converts_quantities():
    from nanofb.analysis import sampled_region

    d = PRESETS["weak-noise-fast"]
    k_x, Ts = np.array([1.0, 3.0, 10.0]), np.array([1e-4, 3e-4, 1e-3])
    plain = sampled_region(d, estimator="ideal", k_x=k_x, Ts=Ts, n_phases=2)
    with_units = sampled_region(d, estimator="ideal", k_x=Q_(k_x * 1e3, "mN/m"), Ts=Q_(Ts * 1e3, "ms"),
                                n_phases=2)
    np.testing.assert_allclose(with_units.radius, plain.radius, rtol=1e-12)
    np.testing.assert_allclose(with_units.x, plain.x, rtol=1e-15)
    with pytest.raises(DesignError, match=r"Ts: wrong dimension"):
        sampled_region(d, estimator="ideal", k_x=k_x, Ts=Q_(Ts, "nm"), n_phases=2)
