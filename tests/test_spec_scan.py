"""The spec items a user states: scan_length, the slip bounds, the calibration offset (docs/design.md)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from nanofb import PRESETS
from nanofb._design_file import design_to_toml, loads_design
from nanofb._params import DesignError, Spec, Uncertainty

BASE = """[design]
name = "scan"

[plant]
k_c = "1.0 N/m"
m = "5e-11 kg"
F_f0 = "10.0 nN"
F_f1 = "1.0 nN"
F_f2 = "15.0 nN"
v_1 = "1.0 nm/s"
a = "0.25 nm"
D_xi = "2e-11 nN**2*s"
D_eta = "1e-12 nN**2*s"

[motion]
v_star = "3.0 nm/s"

[controller]
k_x = "100.0 N/m"
k_I = "10000.0 N/(m*s)"
T = "0.001 s"
gamma_ft = "1.0 1/s"
Ts = "1e-05 s"
estimator = "kalman"

[spec]
"""


def test_scan_length_in_nm_or_in_lattice_constants_round_trips_through_the_writer():
    d = loads_design(BASE + 'scan_length = "2 nm"\nslip_max = "0.05 nm"\ndissipation_max = "4e-18 J"\n')
    assert (d.spec.scan_length, d.spec.slip_max, d.spec.dissipation_max) == (2.0, 0.05, pytest.approx(4.0))
    assert loads_design(design_to_toml(d)) == d
    sites = loads_design(BASE + "scan_sites = 40\n")
    assert sites.spec.scan_length == pytest.approx(40 * 0.25)  # scan_sites times the lattice constant
    text = design_to_toml(sites)
    assert 'scan_length = "10.0 nm"' in text and loads_design(text) == sites
    default = loads_design(BASE + "robust = false\n")
    assert default.spec.scan_length is None and default.spec_or_default.scan_length_limit(default) == 5.0


@pytest.mark.parametrize(("line", "message"), [
    ('scan_length = "-1 nm"', "spec.scan_length: must be > 0"),
    ('scan_length = "2 s"', "spec.scan_length"),
    ("scan_sites = 0", "spec.scan_sites: must be > 0"),
    ('scan_sites = 4\nscan_length = "1 nm"', "give either"),
    ('slip_max = "0 nm"', "spec.slip_max: must be > 0"),
    ('dissipation_max = "1 nN"', "spec.dissipation_max"),
])
def test_bad_spec_values_are_one_line_errors_naming_the_key(line, message):
    with pytest.raises(DesignError, match=message.split(":")[0].replace(".", r"\.")) as err:
        loads_design(BASE + line + "\n")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_bad_scan_length_on_the_command_line_exits_2_with_one_line(tmp_path, capsys):
    from nanofb.cli import main

    path = tmp_path / "bad.toml"
    path.write_text(BASE + 'scan_length = "-3 nm"\n', encoding="utf-8")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "spec.scan_length" in err[0] and path.name in err[0]
    assert "Traceback" not in err[0]


def test_default_duration_judges_at_least_the_scan_length():
    from nanofb.validate import default_t_end
    from nanofb.validate._spec import judged_travel, scan_t_end

    d = loads_design(BASE + 'scan_length = "3 nm"\n')
    assert scan_t_end(d) == pytest.approx(2 * 3.0 / 3.0)
    t = default_t_end(d, 1e-3)  # a fast loop: 10 tau = 0.01 s, far below the scan's 2 s
    assert judged_travel(d, t) >= 3.0 - 1e-12 and t == pytest.approx(2.0)
    # the default scan, 20 lattice constants, outlasts the old floor 4 a/v*
    plain = loads_design(BASE + "robust = false\n")
    assert judged_travel(plain, default_t_end(plain, 1e-3)) >= 20 * 0.25 - 1e-12
    # a slow loop still gets its 10 tau
    assert default_t_end(d, 0.5) == pytest.approx(5.0)


def test_calibration_offset_is_eps_F_f_over_k_c_and_worst_at_a_corner():
    from nanofb.validate import calibration_offset, worst_calibration_offset

    d = loads_design(BASE + "robust = false\n")
    ff = 10.0 + math.log(3.0)  # F_f(v*) = F_f0 + F_f1 ln(v*/v_1)
    up = replace(d, uncertainty=Uncertainty(Dk_c=0.01))
    assert calibration_offset(up) == pytest.approx(0.01 * ff / 1.01, rel=1e-12)  # the 0.11 nm
    assert calibration_offset(replace(d, uncertainty=Uncertainty(Dk_c=-0.01))) == pytest.approx(
        -0.01 * ff / 0.99, rel=1e-12)
    assert calibration_offset(up, "ideal") == 0.0 and calibration_offset(d) == 0.0
    box = replace(d, uncertainty=Uncertainty(Dk_c=0.01, DF_f0=1.0, DF_f1=0.1, DF_f2=2.0))
    worst = 0.01 * (11.0 + 1.1 * math.log(3.0)) / 0.99  # largest friction through the softest spring
    assert worst_calibration_offset(box) == pytest.approx(worst, rel=1e-12)


def test_validate_says_its_cost_runs_the_scan_and_judges_the_calibration_offset():
    from nanofb.validate import validate_design

    d = loads_design(BASE + 'scan_length = "0.6 nm"\nslip_max = "0.2 nm"\ndissipation_max = "3 nN*nm"\n')
    d = replace(d, uncertainty=Uncertainty(Dk_c=0.01))
    res = validate_design(d, n_paths=3, corners=False, samples=0, progress=False)
    assert 0.5 * 3.0 * res.t_end >= 0.6 - 1e-12  # the stationary half spans the scan
    assert any(n.startswith("estimated cost: about") and "travel judged" in n for n in res.notes)
    cal = res.check["calibration_offset"]
    assert not cal.passed and cal.lhs == pytest.approx(0.01 * (10 + math.log(3)) / 0.99 * 1e-9, rel=1e-9)
    assert cal.rhs == pytest.approx(0.0625e-9)  # mean_error_max defaults to a/4
    assert "calibration offset" in res.check["mean_error"].description  # beside the measured error
    names = {c.name for c in res.check.conditions}
    assert {"no_stick_slip_paths", "slip_max", "dissipation_max"} <= names
    (name, ps), = res.slips
    assert res.check["slip_max"].lhs == pytest.approx(ps.max_slip_nm * 1e-9)
    assert res.check["dissipation_max"].shown[2] == "nN*nm"
    assert res.to_dict()["slips"][name]["threshold"] == 2.0
    assert any(n.startswith(f"{name}: mean error") and "largest slip" in n for n in res.notes)
    # the nominal run's offset is zero: the controller and the plant share k_c
    assert res.calibration_offsets == ((d.name, 0.0),)


def test_a_shorter_t_end_than_the_scan_is_noted():
    from nanofb.validate import validate_design

    d = replace(PRESETS["weak-noise-quiet"], spec=Spec(scan_length=1.0))
    d = replace(d, controller=replace(d.controller, k_x=100.0, k_I=1e4, T=1e-3, Ts=1e-5, estimator="kalman"))
    res = validate_design(d, n_paths=3, t_end=0.1, progress=False)
    assert any("less than spec scan_length = 1 nm" in n for n in res.notes)
