"""`nanofb check`: values against closed forms, pass/fail logic, JSON, JUnit, exit codes."""

import itertools
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from nanofb import PRESETS, DesignError, dump_design
from nanofb.check import CONDITIONS, CheckResult, Condition, assert_design_ok, check_design, condition_names
from nanofb.cli import main

PAPER = PRESETS["paper-feedback"]
UNC = PRESETS["paper-uncertain"]
ISSUE_NAMES = ("filtering", "weak_noise_position", "weak_noise_velocity", "kI_nominal")
ISSUE_UNCERTAIN = ("uncertainty_delta_x", "uncertainty_F_f1", "kI_robust")


def _good_design():
    """A design meeting every condition: weak lattice, fast window, quiet sensor, weak noise."""
    d = PRESETS["weak-noise"]
    return replace(d, plant=replace(d.plant, F_f2=0.25, D_eta=1e-10),
                   controller=replace(d.controller, k_x=10.0, T=1e-4), name="good")


@pytest.fixture(scope="module")
def paper():
    return check_design(PAPER)


@pytest.fixture(scope="module")
def unc():
    return check_design(UNC)


def test_names(paper, unc):
    sampled = ("sampled_loop_stable", "settled_loop_map_stable")  # after the table (a hot tip: both)
    assert paper.names() == condition_names(uncertain=False) + sampled
    assert unc.names() == CONDITIONS + sampled
    assert set(ISSUE_NAMES) <= set(paper.names()) and not set(ISSUE_UNCERTAIN) & set(paper.names())
    assert set(ISSUE_NAMES + ISSUE_UNCERTAIN) <= set(unc.names())


def test_paper_values_against_closed_forms_in_si(paper):
    # SI: F in N, lengths in m, m in kg
    kc, kx, m, F0, F1, F2, v1, a = 1, 5, 5e-11, 10e-9, 1e-9, 15e-9, 1e-9, 0.25e-9
    D, vs, T, g = 1e-20, 3e-9, 0.1, 1
    expect = {
        "filtering": (g, 1 / T),
        "weak_noise_position": (D, 2 * F1 * (kc + kx) * a**2 / vs),
        "weak_noise_velocity": (D, 2 * F1 * m * vs),
        "kI_nominal": (1.0, F1 * (kc + kx) / (m * vs)),
        "weak_noise_position_kI": (D, 2 * (F1 * (kc + kx) - 1.0 * m * vs) * a**2 / vs),
        "estimator_loop_well_posed": (2 * np.pi * F2 / a, kc + kx),
        "filter_dc_gain": ((1 - (1 - np.exp(-g * T)) / (g * T)) * (F0 + F1 * np.log(vs / v1)) / kc,
                           a / (2 * np.pi)),
        "measurement_noise": (np.sqrt(1e-22 * (1 - np.exp(-2 * g * T)) / (2 * g * T**2)) / kc,
                              a / (2 * np.pi)),
    }
    for name, (lhs, rhs) in expect.items():
        c = paper[name]
        assert c.lhs == pytest.approx(lhs, rel=1e-10), name
        assert c.rhs == pytest.approx(rhs, rel=1e-10), name
        assert c.ratio == pytest.approx(lhs / rhs, rel=1e-10), name
    assert paper["weak_noise_velocity"].ratio == pytest.approx(3.33e7, rel=1e-2)
    assert paper["kI_nominal"].rhs == pytest.approx(4e10)
    assert paper["filtering"].passed and not paper["weak_noise_velocity"].passed
    assert not paper["estimator_loop_well_posed"].passed and not paper["filter_dc_gain"].passed
    assert paper["filter_lattice_tracking"].unit == "m" and paper["kI_nominal"].unit == "N/(m*s)"


def test_paper_uncertain_values(unc):
    delta_x = 0.1 + 2 * np.pi * 15 * 0.01 / 0.0625 + 2 * np.pi * 0.1 / 0.25
    assert unc["uncertainty_delta_x"].lhs == pytest.approx(delta_x)
    assert unc["uncertainty_delta_x"].rhs == pytest.approx(6.0) and not unc["uncertainty_delta_x"].passed
    assert unc["uncertainty_F_f1"].lhs == pytest.approx(0.1e-9) and unc["uncertainty_F_f1"].passed
    assert unc["kI_robust"].rhs < 0 and not unc["kI_robust"].passed
    L = 0.25 * 0.24 / (2 * np.pi * 0.01)  # travel [nm] for a 1 rad drift
    assert unc["lattice_mismatch_travel"].rhs == pytest.approx(L * 1e-9)
    assert unc["lattice_mismatch_travel"].lhs == pytest.approx(60e-9)


def _hand_ma1(kc, kx, F2, a, v, th, ps):
    """m a1 of the uncertain cubic, typed from the hand derivation (kappa = k_c'/k_c)."""
    kap = (kc + v["Dk_c"]) / kc
    return (kc + v["Dk_c"] + kap * kx - kap * F2 * 2 * np.pi / a * np.cos(th)
            + (F2 + v["DF_f2"]) * 2 * np.pi / (a + v["Da"]) * np.cos(th + ps))


def _brute(design, travel, kind):
    u = design.uncertainty
    p, c = design.plant, design.controller
    th = np.linspace(0, 2 * np.pi, 241)
    best = np.inf
    for sk, sf, s1, da in itertools.product((-1, 1), (-1, 1), (-1, 1), np.linspace(-1, 1, 21)):
        v = {"Dk_c": sk * abs(u.Dk_c), "DF_f2": sf * abs(u.DF_f2), "Da": da * abs(u.Da)}
        drift = 2 * np.pi * travel * (1 / (p.a + v["Da"]) - 1 / p.a)
        psi = np.linspace(min(0, drift), max(0, drift), 121) if travel else np.zeros(1)
        TH, PS = np.meshgrid(th, psi)
        ma1 = _hand_ma1(p.k_c, c.k_x, p.F_f2, p.a, v, TH, PS)
        if kind == "ma1":
            best = min(best, ma1.min())
        else:
            F1 = p.F_f1 + s1 * abs(u.DF_f1)
            kap = (p.k_c + v["Dk_c"]) / p.k_c
            best = min(best, (F1 * ma1 / (kap * p.m * design.motion.v_star)).min())
    return best


@pytest.mark.parametrize("travel", [0.0, 0.5, 60.0])
def test_exact_robust_conditions_against_brute_force(travel):
    r = check_design(UNC, travel=travel)
    stiff = UNC.plant.k_c + UNC.controller.k_x
    brute = _brute(UNC, travel, "ma1")
    found = stiff - r["uncertainty_delta_x_exact"].lhs
    # the search must reach the brute-force minimum (grid of 241 x 121 x 21 points) and not go below
    # what the drift set allows: |found - brute| within the brute-force grid's resolution
    assert found <= brute + 1e-6 * abs(brute)
    assert found >= brute - 2e-3 * abs(brute)
    kI = _brute(UNC, travel, "kI")
    assert r["kI_robust_exact"].rhs <= kI + 1e-6 * abs(kI)
    assert r["kI_robust_exact"].rhs >= kI - 2e-3 * abs(kI)


def test_exact_robust_at_zero_travel_closed_form():
    """Da = Dphi = 0: m a1 = k_c' + kappa k_x - |F_f2' - kappa F_f2| 2 pi/a at the worst theta."""
    u = replace(UNC.uncertainty, Da=0.0, Dphi=0.0)
    d = replace(UNC, uncertainty=u)
    r = check_design(d, travel=0.0)
    p, kx = d.plant, d.controller.k_x
    worst = min(
        p.k_c + sk * u.Dk_c + (1 + sk * u.Dk_c / p.k_c) * kx
        - abs(p.F_f2 + sf * u.DF_f2 - (1 + sk * u.Dk_c / p.k_c) * p.F_f2) * 2 * np.pi / p.a
        for sk, sf in itertools.product((-1, 1), (-1, 1))
    )
    assert p.k_c + kx - r["uncertainty_delta_x_exact"].lhs == pytest.approx(worst, rel=1e-9)
    assert r["lattice_mismatch_travel"].rhs == math.inf and r["lattice_mismatch_travel"].passed


def test_margin_logic():
    r10, r11 = check_design(PAPER, margin=10), check_design(PAPER, margin=11)
    assert r10["filtering"].passed and not r11["filtering"].passed  # gamma_ft T = 0.1 exactly
    assert r10["kI_nominal"].passed and r11["kI_nominal"].passed      # "<" ignores the margin
    assert check_design(PAPER, margin=1)["weak_noise_position"].passed
    for bad in (0.5, math.nan, math.inf, "10"):
        with pytest.raises(DesignError, match="margin"):
            check_design(PAPER, margin=bad)
    with pytest.raises(DesignError, match="travel"):
        check_design(UNC, travel=-1.0)
    with pytest.raises(TypeError):
        check_design(PAPER, 10.0)  # keyword-only options


def test_gain_dependence(unc):
    flags = {c.name: c.gain_dependent for c in unc.conditions}
    assert flags["filtering"] and flags["kI_nominal"] and flags["weak_noise_position"]
    assert flags["estimator_loop_well_posed"] and flags["filter_dc_gain"] and flags["kI_robust_exact"]
    assert not flags["weak_noise_velocity"] and not flags["uncertainty_F_f1"]
    assert not flags["lattice_mismatch_travel"]


def test_good_design_passes_and_assertion_helper(tmp_path):
    good = _good_design()
    assert check_design(good).all_passed
    path = dump_design(good, tmp_path / "good.toml")
    assert isinstance(assert_design_ok(path), CheckResult)
    assert main(["check", str(path)]) == 0
    with pytest.raises(AssertionError, match="weak_noise_velocity") as exc:
        assert_design_ok("preset:paper-feedback")
    assert "estimator_loop_well_posed" in str(exc.value) and "filtering" not in str(exc.value)
    with pytest.raises(AssertionError, match="kI_robust"):
        assert_design_ok(UNC)


def test_cli_json_is_one_object_in_si(capsys):
    assert main(["check", str(EXAMPLES / "paper-uncertain.toml"), "--json"]) == 1
    out = capsys.readouterr().out
    doc = json.loads(out)  # the whole of stdout is one JSON document
    assert set(doc) >= {"design", "all_passed", "conditions"}
    assert doc["design"] == "paper-uncertain" and doc["all_passed"] is False
    for c in doc["conditions"]:
        assert set(c) >= {"name", "passed", "lhs", "rhs", "unit", "ratio", "source"}
        assert isinstance(c["passed"], bool) and isinstance(c["source"], str)
    byname = {c["name"]: c for c in doc["conditions"]}
    assert byname["weak_noise_velocity"]["rhs"] == pytest.approx(3e-28)   # N**2 s
    assert byname["filter_dc_gain"]["unit"] == "m"


def test_cli_table_junit_and_exit_codes(capsys, tmp_path):
    junit = tmp_path / "report.xml"
    assert main(["check", "preset:paper-uncertain", "--junit", str(junit), "--travel", "0.06 um"]) == 1
    out = capsys.readouterr().out
    for name in CONDITIONS:
        assert name in out
    assert "FAIL" in out and "Upper bound of kI" in out
    suite = ET.parse(junit).getroot()
    cases = suite.findall("testcase")
    # the CLI adds the sampled-data conditions (hot tip here: both) to those of check_design
    assert [c.get("name") for c in cases][-2:] == ["sampled_loop_stable", "settled_loop_map_stable"]
    assert len(cases) == len(CONDITIONS) + 2 == int(suite.get("tests"))
    assert int(suite.get("failures")) == sum(1 for c in cases if c.find("failure") is not None) > 0
    # unusable input: exit 2, one line on stderr, no traceback
    for argv in (["check", str(tmp_path / "missing.toml")], ["check", "preset:nope"],
                 ["check", "preset:paper-feedback", "--margin", "0.5"],
                 ["check", "preset:paper-feedback", "--travel", "3 s"],
                 ["check", "preset:paper-feedback", "--travel", "-1 nm"],
                 ["check", "preset:paper-feedback", "--junit", str(tmp_path / "no" / "dir.xml")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("nanofb check: error:")
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_TOML.replace('k_x = "5 N/m"', 'k_x = "5 m"'))
    assert main(["check", str(bad)]) == 2
    assert "controller.k_x" in capsys.readouterr().err


EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PAPER_TOML = (EXAMPLES / "paper-feedback.toml").read_text()


def test_result_objects(paper):
    c = paper["filtering"]
    assert isinstance(c, Condition) and c.relation == "<<" and c.source == "Filtering condition"
    with pytest.raises(ValueError, match="relation"):
        replace(c, relation="<=")
    with pytest.raises(KeyError, match="no condition"):
        paper["nope"]
    d = paper.to_dict()
    assert d["travel"] == pytest.approx(60e-9) and d["margin"] == 10.0
    h = paper.plot()
    assert len(h.axes.patches) == len(paper.conditions) == len(h.lines["bars"])
    nan_cond = replace(c, lhs=math.nan, ratio=math.nan, passed=False)
    assert nan_cond.to_dict()["lhs"] is None
    json.loads(CheckResult("x", (nan_cond,), 10.0, 0.0).to_json())
