"""``spec_limits``: the named limit is the one that fails (relaxed to the computed value, the spec is met)."""

import math
from dataclasses import replace

import pytest

from nanofb import PRESETS
from nanofb._params import Spec
from nanofb.analysis import sampled_loop
from nanofb.design import spec_limits
from nanofb.design._screen import Candidate, predict
from nanofb.validate import validate_design

WEAK = PRESETS["weak-noise"]


def _with_noise(d, **noise):
    return replace(d, plant=replace(d.plant, **noise))


@pytest.fixture(scope="module")
def weak_report():
    return spec_limits(WEAK)


def test_the_per_source_covariances_add_up_to_the_full_analysis():
    """sigma_x^2 = D_xi p_xi + D_eta p_eta (the closed-form noise solve rests on it)."""
    d = _with_noise(WEAK, D_eta=3e-11)
    for cand in (Candidate("direct", True, 1e-5, 100.0, 1e4), Candidate("kalman", False, 1e-5, 1000.0, 1e5)):
        p = predict(d, cand)
        params = {"D_xi": d.plant.D_xi, "D_eta": d.plant.D_eta} if cand.estimator == "kalman" else {}
        full = sampled_loop(cand.apply(d), estimator=cand.estimator, feedforward=cand.feedforward, n_phases=4,
                            periodic=False, **params)
        assert p.sigma_x() == pytest.approx(full.sigma_x, rel=1e-6)
        assert p.sigma_v() == pytest.approx(full.sigma_v, rel=1e-6)


def test_weak_noise_is_limited_by_D_eta(weak_report):
    r = weak_report
    assert not r.feasible
    keys = {lim.spec_key for lim in r.limits}
    assert "sigma_x_max" in keys
    assert {lim.limited_by for lim in r.limits} == {"D_eta"}
    need = r.limits[0].needed
    assert 0 < need < WEAK.plant.D_eta
    assert all("nN**2*s" in line and "needed D_eta <=" in line for line in r.lines())


def test_relaxing_D_eta_to_the_needed_value_meets_the_spec_and_more_does_not(weak_report):
    need = weak_report.limits[0].needed
    assert spec_limits(_with_noise(WEAK, D_eta=0.8 * need)).feasible
    above = spec_limits(_with_noise(WEAK, D_eta=1.5 * need))
    assert not above.feasible and above.limits[0].limited_by == "D_eta"


def test_the_relaxed_plant_passes_a_short_simulation(weak_report):
    """At 0.8x the needed D_eta the screen's best candidate passes the simulated spec (8 paths)."""
    need = weak_report.limits[0].needed
    d = _with_noise(WEAK, D_eta=0.8 * need)
    r = spec_limits(d)
    feasible = [p for p in r.predictions if p.score(Spec(), d) < 1.0]
    cand = max(feasible, key=lambda p: p.candidate.Ts).candidate  # the cheapest to simulate
    res = validate_design(cand.apply(d), n_paths=8, seed=3, progress=False)
    assert res.all_passed, res.check.table()


def test_paper_noise_is_limited_by_the_thermal_noise():
    r = spec_limits(PRESETS["paper-feedback"])
    assert not r.feasible and {lim.limited_by for lim in r.limits} == {"D_xi"}
    need = r.limits[0].needed
    # the velocity-noise item: V_v = D_xi v*/(2 F_f1 m) of the over-damped tip is gain independent
    p = PRESETS["paper-feedback"].plant
    v = PRESETS["paper-feedback"].motion.v_star
    closed = (v / 3.0) ** 2 * 2.0 * p.F_f1 * p.m / v  # (v*/3)^2 = D_xi v*/(2 F_f1 m)
    assert need == pytest.approx(closed, rel=0.1)
    assert spec_limits(_with_noise(PRESETS["paper-feedback"], D_xi=0.8 * need, D_eta=0.0)).feasible


def test_a_slow_controller_is_limited_by_Ts_min():
    """Ts_min = 1 ms: the held command's force error limits; the needed Ts is the closed form."""
    d = _with_noise(WEAK, D_eta=1e-12)
    r = spec_limits(d, Spec(Ts_min=1e-3))
    lim = next(lim for lim in r.limits if lim.limited_by == "Ts_min")
    p = d.plant
    assert lim.needed == pytest.approx(0.1 * p.F_f1 / ((2 * math.pi * p.F_f2 / p.a + p.k_c) * 3.0), rel=1e-12)
    assert spec_limits(d, Spec(Ts_min=0.9 * lim.needed)).feasible


def test_a_robust_spec_is_limited_by_the_box_and_the_scaled_box_passes():
    """A k_c mismatch multiplies the estimate's loop gain by about (Dk_c/k_c)(k_x/k_c): the paper's box
    (10 % in k_c) is refused by the closed-form calibration limit before any screening; scaled to 0.9x
    that limit, the sampled analysis judges its corners, and the box scaled by its factor passes."""
    from nanofb.design._limits import _scaled

    d = replace(PRESETS["weak-noise-quiet"], uncertainty=PRESETS["paper-uncertain"].uncertainty)
    r = spec_limits(d)
    assert not r.feasible and r.best is None and [lim.limited_by for lim in r.limits] == ["Dk_c"]
    need = r.limits[0].allowed
    assert 0 < need < 0.1 and "needs |Dk_c|/k_c <= " in r.limits[0].text
    d = _scaled(d, 0.9 * need / 0.1)
    r = spec_limits(d)
    if not r.feasible:
        lim = next(lim for lim in r.limits if lim.limited_by == "uncertainty")
        assert 0 < lim.needed < 1
        d = _scaled(d, 0.9 * lim.needed)
    assert spec_limits(d).feasible
