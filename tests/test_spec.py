"""The ``[spec]`` section and the controller-choice keys: parsing, bad input, round trip, defaults."""

from dataclasses import replace
from pathlib import Path

import pytest

from nanofb import PRESETS, DesignError, design_to_toml, loads_design
from nanofb._params import Spec
from nanofb._presets import example_toml
from nanofb.cli import main

ROOT = Path(__file__).resolve().parents[1]
GOOD = (ROOT / "examples" / "paper-feedback.toml").read_text(encoding="utf-8")


def _with(section_lines: str, controller_lines: str = "") -> str:
    text = GOOD.replace("[controller]\n", "[controller]\n" + controller_lines)
    return text + ("\n[spec]\n" + section_lines if section_lines else "")


def _err(text: str) -> str:
    with pytest.raises(DesignError) as info:
        loads_design(text, "f.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("f.toml: ")
    return msg


def test_spec_parsed_with_units_and_defaults():
    d = loads_design(_with('sigma_x_max = "50 pm"\nTs_min = "2 us"\nk_x_max = "1e4 N/m"\nrobust = false\n'
                           'stick_slip = "allow"\nstick_slip_threshold = 3\n'))
    s = d.spec
    assert s.sigma_x_max == pytest.approx(0.05) and s.Ts_min == pytest.approx(2e-6) and s.k_x_max == 1e4
    assert s.stick_slip == "allow" and s.stick_slip_threshold == 3.0 and s.robust is False
    assert s.mean_error_limit(d) == d.plant.a / 4  # absent: a/4
    assert Spec().sigma_x_limit(d) == d.plant.a / 4 and Spec().Ts_min == 1e-6
    assert Spec().is_robust(PRESETS["paper-uncertain"]) and not Spec().is_robust(PRESETS["paper-feedback"])
    assert not Spec(robust=False).is_robust(PRESETS["paper-uncertain"])


@pytest.mark.parametrize(("spec", "controller", "key", "words"), [
    ('sigma_x_max = "1 s"', "", "spec.sigma_x_max", "wrong dimension"),
    ('sigma_x_max = "-1 nm"', "", "spec.sigma_x_max", "must be > 0"),
    ('mean_error_max = "0 nm"', "", "spec.mean_error_max", "must be > 0"),
    ('stick_slip = "maybe"', "", "spec.stick_slip", "expected one of"),
    ('stick_slip = true', "", "spec.stick_slip", "expected one of"),
    ('robust = "yes"', "", "spec.robust", "true or false"),
    ("stick_slip_threshold = 0.5", "", "spec.stick_slip_threshold", "plausible range"),
    ('Ts_min = "0 s"', "", "spec.Ts_min", "must be > 0"),
    ('k_x_min = "10 N/m"\nk_x_max = "1 N/m"', "", "spec.k_x_min", "exceeds k_x_max"),
    ('k_I_max = "1 N/m"', "", "spec.k_I_max", "wrong dimension"),
    ('bogus = "1 nm"', "", "spec.bogus", "unknown key"),
    ("", 'estimator = "ideal"\n', "controller.estimator", "idealizations"),
    ("", 'estimator = "nope"\n', "controller.estimator", "expected one of"),
    ("", 'feedforward = "true"\n', "controller.feedforward", "true or false"),
    ("", 'estimator = "kalman"\nlowpass_tau = "1 ms"\n', "controller.lowpass_tau", "direct estimator only"),
    ("", 'lowpass_tau = "-1 ms"\nestimator = "direct"\n', "controller.lowpass_tau", "must be > 0"),
    ("", 'kalman_disturbance = "1 nN**2/s"\n', "controller.kalman_disturbance", "kalman estimator only"),
])
def test_bad_spec_and_controller_keys_are_one_line_errors(spec, controller, key, words):
    msg = _err(_with(spec, controller))
    assert key in msg and words in msg, msg


def test_bad_spec_exits_2_from_every_command(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(_with('stick_slip = "maybe"'), encoding="utf-8")
    for argv in (["check", str(bad)], ["validate", str(bad)], ["design", str(bad), "--validate"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "spec.stick_slip" in err and "Traceback" not in err


def test_round_trip_through_the_writer_and_the_example():
    base = PRESETS["weak-noise"]
    ctrl = replace(base.controller, estimator="direct", feedforward=False, lowpass_tau=1e-3)
    d = replace(base, controller=ctrl,
                spec=Spec(sigma_x_max=0.01, k_x_max=1e4, robust=False, stick_slip="allow"))
    assert loads_design(design_to_toml(d)) == d
    assert loads_design(example_toml(d)) == d
    k = replace(base, controller=replace(base.controller, estimator="kalman", kalman_design_phase=0.5,
                                         kalman_disturbance=2.0))
    assert loads_design(design_to_toml(k)) == k
    # a default choice is not written: old files stay as they were
    assert "estimator" not in design_to_toml(base) and "[spec]" not in design_to_toml(base)


def test_values_stay_numeric_and_the_choice_maps_to_the_registry():
    from nanofb.sim import design_controller

    base = PRESETS["weak-noise"]
    ctrl = replace(base.controller, estimator="direct", lowpass_tau=1e-3, feedforward=False)
    d = replace(base, controller=ctrl)
    assert all(isinstance(v, float) for v in d.values().values())
    assert design_controller(**d.controller.choice()).name == "direct(tau=0.001, feedforward=off)"


def test_simulate_uses_the_designs_estimator_by_default():
    from nanofb.sim import simulate

    base = PRESETS["weak-noise-quiet"]
    ctrl = replace(base.controller, k_x=100.0, k_I=1e4, T=1e-3, Ts=1e-5, estimator="kalman")
    d = replace(base, controller=ctrl)
    a = simulate(d, t_end=2e-3, n_paths=2, progress=False)
    b = simulate(d, controller="kalman", t_end=2e-3, n_paths=2, progress=False)
    assert a.ds.attrs["controller"] == "kalman"
    assert (a.ds["x"].values == b.ds["x"].values).all()


def _designed():
    base = PRESETS["weak-noise-quiet"]
    ctrl = replace(base.controller, k_x=100.0, k_I=1e4, T=1e-3, Ts=1e-5, estimator="kalman")
    return replace(base, controller=ctrl)


def test_validate_judges_the_spec_in_nm_with_the_prediction_beside():
    from nanofb.validate import Z95, validate_design

    d = replace(_designed(), spec=Spec(sigma_x_max=1e-6))  # far below the thermal spread
    res = validate_design(d, n_paths=4, t_end=0.4, progress=False)
    c = res.check["sigma_x"]
    assert not c.passed and c.shown[2] == "nm" and c.rhs == pytest.approx(1e-15)
    run = res.runs[0]["stationary"]
    assert c.lhs == pytest.approx((run["sigma_x_nm"] + Z95 * run["sigma_x_se_nm"]) * 1e-9, rel=1e-9)
    assert "linear prediction: sampled loop (kalman)" in c.description
    assert res.prediction is not None and res.prediction.sigma_x_sampled > 0
    assert "corner" not in res.summary_line() and not res.robust


def test_validate_warns_on_a_short_run_and_refuses_a_non_multiple_of_Ts():
    from nanofb._inputs import InputError
    from nanofb.validate import validate_design

    d = _designed().with_gains(k_I=1e3)  # slow integral pole: tau ~ (k_c + k_x)/k_I = 0.1 s
    res = validate_design(d, n_paths=3, t_end=0.06, progress=False)
    tau = res.prediction.tau_slowest
    assert 0.06 < 5 * tau and any("shorter than 5 tau" in n for n in res.notes)
    with pytest.raises(InputError, match="multiple of Ts"):
        validate_design(d, n_paths=3, t_end=0.1000005, progress=False)
