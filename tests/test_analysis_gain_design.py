"""Gain design: conditions from nanofb check, objectives, plant-fixed conditions, bad input."""

import math

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from nanofb import PRESETS, DesignError, load_design  # noqa: E402
from nanofb.analysis import design_gains, uncertainty_scale_margin  # noqa: E402
from nanofb.check import (
    check_design,  # noqa: E402
    margin_decades,  # noqa: E402
)

FEEDBACK = PRESETS["paper-feedback"]
BOUNDS = {"k_x": (0.0, 3000.0), "k_I": (1e-3, 1e10)}


@pytest.fixture(scope="module")
def margin_design():
    return design_gains(FEEDBACK, bounds=BOUNDS, n_grid=11, progress=False)


#: The sampled loop of paper-feedback (window filter, Ts = 1 ms, hot tip) is unstable at every gain
#: of the box (radius 3.09: the feed-forward's held lattice curvature); the search cannot meet it
SAMPLED = {"sampled_loop_stable", "settled_loop_map_stable"}


def test_margin_design_passes_every_adjustable_condition(margin_design):
    r = margin_design
    assert {m.name for m in r.unmet} == SAMPLED and not r.success  # named, never presented as met
    assert all(n in r.message for n in SAMPLED)
    full = check_design(r.design)
    assert r.check.conditions == full.conditions  # judged by the gate itself
    adjustable = {m.name for m in r.margins if m.adjustable}
    assert {"kI_nominal", "estimator_loop_well_posed", "weak_noise_position"} <= adjustable
    for c in full.conditions:
        if c.name in adjustable - SAMPLED:
            assert c.passed, c.name
    # the starting gains fail the estimator-loop condition; the design fixes it
    assert not check_design(FEEDBACK)["estimator_loop_well_posed"].passed


def test_plant_fixed_condition_reported_with_what_it_needs(margin_design):
    r = margin_design
    names = {m.name for m in r.fixed_by_plant}
    assert "weak_noise_velocity" in names
    c = check_design(FEEDBACK)["weak_noise_velocity"]
    m = next(m for m in r.margins if m.name == "weak_noise_velocity")
    assert f"{c.rhs * 1e18 / 10:.3g} nN**2*s" in m.need and not m.gain_dependent  # shown in nN**2*s
    assert m.margin == pytest.approx(math.log10(c.rhs / 10 / c.lhs), rel=1e-12)
    assert {m.name for m in r.not_varied} >= {"measurement_noise"}  # T, gamma_ft were not varied


def test_margin_is_maximal_on_a_finer_check(margin_design):
    """No point of an independent random sample of the box has a larger smallest margin."""
    r = margin_design
    adjustable = [m.name for m in r.margins if m.adjustable and m.name not in SAMPLED]
    best = min(m.margin for m in r.margins if m.name in adjustable)
    rng = np.random.default_rng(4)
    for _ in range(30):
        kx = rng.uniform(*BOUNDS["k_x"])
        kI = 10 ** rng.uniform(-3, 10)
        c = check_design(FEEDBACK.with_gains(k_x=kx, k_I=kI), sampled=False)
        worst = min(margin_decades(x.lhs, x.rhs, x.relation, 10.0)
                    for x in c.conditions if x.name in adjustable)
        assert worst <= best + 1e-9


def test_variance_objective():
    r = design_gains(FEEDBACK, objective="variance", bounds={"k_x": (400.0, 800.0), "k_I": (1.0, 1e3)},
                     n_grid=7, progress=False)
    assert {m.name for m in r.unmet} == SAMPLED  # the continuous ones pass
    assert r.gains["k_x"] == pytest.approx(800.0, rel=1e-6)   # V_x falls with k_x
    v = r.design.values()
    den = v["F_f1"] * (v["k_c"] + v["k_x"]) - v["k_I"] * v["m"] * v["v_star"]
    exact = v["D_xi"] * v["v_star"] / (2 * den)
    assert r.objective_value == pytest.approx(exact, rel=1e-9)


def test_conflicting_filter_conditions_are_reported():
    r = design_gains(FEEDBACK, variables=("k_x", "k_I", "T", "gamma_ft"), n_grid=4, refine=False,
                     progress=False)
    unmet = {m.name for m in r.unmet}
    # a window long enough to average the force noise cannot follow the lattice force: no T does both
    assert {"measurement_noise", "filter_lattice_tracking"} & unmet
    assert not r.success and "still fail" in r.message


def test_robust_objective_increases_the_tolerated_box():
    d = PRESETS["paper-uncertain"]
    r = design_gains(d, objective="robust", bounds={"k_x": (0.0, 3000.0), "k_I": (1e-3, 1e6)}, n_grid=5,
                     refine=False, progress=False)
    rho = uncertainty_scale_margin(r.design)
    assert rho == pytest.approx(r.objective_value, rel=1e-6)
    assert rho > 1.0 > uncertainty_scale_margin(d)


def test_bad_input():
    with pytest.raises(DesignError, match="objective"):
        design_gains(FEEDBACK, objective="fastest")
    with pytest.raises(DesignError, match="variables"):
        design_gains(FEEDBACK, variables=("k_x", "m"))
    with pytest.raises(DesignError, match="bounds.k_x"):
        design_gains(FEEDBACK, bounds={"k_x": (5.0, 1.0)})
    with pytest.raises(DesignError, match="robust"):
        design_gains(FEEDBACK, objective="robust", n_grid=3)


def test_result_round_trips_through_a_design_file(margin_design, tmp_path):
    from nanofb import dump_design

    path = dump_design(margin_design.design, tmp_path / "out.toml")
    back = load_design(path)
    assert back.controller == margin_design.design.controller
    h = margin_design.plot()
    assert len(h.lines["bars"]) == len(margin_design.margins)
