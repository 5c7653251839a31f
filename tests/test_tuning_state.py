"""Tuner state: designs built from widget values, slider ranges."""

import math

import pytest

from nanofb import PRESETS, DesignError, Uncertainty
from nanofb.tuning import KEEP, SLIDERS, SliderSpec, slider_bounds, tuning_state, uncertainty_values


def test_gains_replace_and_name():
    d = tuning_state("paper-feedback", k_x=20.0, k_I=3.0, T=0.05, gamma_ft=2.0)
    c = d.controller
    assert (c.k_x, c.k_I, c.T, c.gamma_ft) == (20.0, 3.0, 0.05, 2.0)
    assert d.name == "paper-feedback-tuned"
    assert d.plant == PRESETS["paper-feedback"].plant
    assert d.uncertainty is None


def test_nothing_changed_keeps_name_and_equality():
    base = PRESETS["paper-uncertain"]
    same = tuning_state(base, k_x=base.controller.k_x)
    assert same == base
    assert tuning_state(base, name="mine").name == "mine"


def test_uncertainty_keep_remove_and_mapping():
    base = PRESETS["paper-uncertain"]
    assert tuning_state(base, uncertainty=KEEP).uncertainty == base.uncertainty
    assert tuning_state(base, uncertainty=None).uncertainty is None
    d = tuning_state("paper-feedback", uncertainty={"Dk_c": 0.2, "Dphi": 0.1})
    assert d.uncertainty == Uncertainty(Dk_c=0.2, Dphi=0.1)
    assert uncertainty_values(d)["Dk_c"] == 0.2
    assert uncertainty_values(PRESETS["paper-feedback"]) == dict.fromkeys(uncertainty_values(d), 0.0)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"T": 0.0}, "controller.T"),
        ({"k_x": -1.0}, "controller.k_x"),
        ({"k_I": math.nan}, "controller.k_I"),
        ({"uncertainty": {"Dk_c": -1.5}}, "uncertainty.Dk_c"),
        ({"uncertainty": {"Dbogus": 1.0}}, "uncertainty.Dbogus"),
    ],
)
def test_invalid_values_raise_one_line_design_error(kwargs, key):
    with pytest.raises(DesignError) as info:
        tuning_state("paper-feedback", **kwargs)
    assert info.value.key == key
    assert "\n" not in str(info.value)


def test_unknown_preset_and_bad_types():
    with pytest.raises(DesignError, match="unknown preset 'nope'"):
        tuning_state("nope")
    with pytest.raises(TypeError):
        tuning_state(42)
    with pytest.raises(TypeError):
        tuning_state("paper-feedback", uncertainty=3.0)


def test_options_are_keyword_only():
    with pytest.raises(TypeError):
        tuning_state("paper-feedback", 5.0)
    with pytest.raises(TypeError):
        tuning_state("paper-feedback", kx=5.0)


def test_slider_ranges_cover_the_paper_and_the_nominal_kI_bound():
    """Every slider spans decades; k_I's covers the paper's value and both sides of the Routh bound."""
    fb = PRESETS["paper-feedback"]
    p, c, v = fb.plant, fb.controller, fb.motion.v_star
    for name, spec in SLIDERS.items():
        assert spec.log and spec.decades >= 3
        assert spec.lo <= getattr(c, name) <= spec.hi
    # closed form of `kI without uncertainties`, typed here independently
    bound = p.F_f1 * (p.k_c + c.k_x) / (p.m * v)
    assert SLIDERS["k_I"].lo < 0.1 * bound and 10 * bound < SLIDERS["k_I"].hi


def test_slider_spec_validation():
    with pytest.raises(ValueError, match="lo < hi"):
        SliderSpec("k_x", "k_x", "N/m", 10.0, 1.0)
    with pytest.raises(ValueError, match="lo > 0"):
        SliderSpec("k_x", "k_x", "N/m", 0.0, 1.0)
    with pytest.raises(ValueError, match="steps"):
        SliderSpec("k_x", "k_x", "N/m", 1.0, 10.0, steps=1)
    lin = SliderSpec("k_x", "k_x", "N/m", 0.0, 10.0, log=False, steps=10)
    assert lin.step == 1.0
    assert math.isclose(SliderSpec("k_x", "k_x", "N/m", 1e-2, 1e4, steps=120).step, 0.05)


@pytest.mark.parametrize("value", [3e-5, 1e-2, 5.0, 1e4, 2.5e7])
def test_slider_bounds_widen_by_whole_decades_just_enough(value):
    spec = SLIDERS["k_x"]
    lo, hi = slider_bounds(spec, value)
    assert lo <= value <= hi
    assert lo <= spec.lo and hi >= spec.hi
    # minimal: one decade less would exclude the value (or reach past the default)
    assert lo == spec.lo or lo * 10 > value
    assert hi == spec.hi or hi / 10 < value
    for k in (lo, hi):
        assert math.isclose(math.log10(k), round(math.log10(k)), abs_tol=1e-9)
