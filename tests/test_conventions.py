"""Conventions across the package: one plot handle, ``_repr_html_``, units in tables, pint Quantities,
JSON and JUnit details, and widget callbacks that show their errors."""

from __future__ import annotations

import importlib
import inspect
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np
import pint
import pytest

from nanofb import PRESETS, DesignError, Plant, loads_design
from nanofb.check import PAPER_NUMBERS, CheckResult, assert_design_ok, check_design, cite
from nanofb.cli import main
from nanofb.plot import PlotHandle

Q_ = pint.UnitRegistry().Quantity
FEEDBACK = PRESETS["paper-feedback"]
UNCERTAIN = PRESETS["paper-uncertain"]
PUBLIC = ("nanofb", "nanofb.analysis", "nanofb.check", "nanofb.sim", "nanofb.tuning", "nanofb.validate",
          "nanofb.report", "nanofb.design")


def _builders():
    from nanofb import analysis, design, sim, tuning, validate
    from nanofb._params import Spec

    bounds = {"k_x": (0.0, 3000.0), "k_I": (1e-3, 1e10)}
    return {
        "CheckResult": lambda: check_design(FEEDBACK),
        "SimResult": lambda: sim.simulate(FEEDBACK, t_end=0.02, n_paths=2, progress=False),
        "RegionResult": lambda: analysis.stability_region(FEEDBACK, k_x=np.linspace(0, 20, 5),
                                                          k_I=np.geomspace(1e-2, 1e12, 5)),
        "FloquetResult": lambda: analysis.floquet(UNCERTAIN, n_sub=32, estimate_error=False),
        "CovarianceResult": lambda: analysis.stationary_covariance(FEEDBACK),
        "PeriodicResult": lambda: analysis.periodic_response(FEEDBACK, n_sub=64),
        "GainDesignResult": lambda: analysis.design_gains(FEEDBACK, bounds=bounds, n_grid=11, progress=False),
        "SettledLoopMap": lambda: analysis.settled_loop_map(FEEDBACK),
        "PoleMap": lambda: tuning.pole_map(UNCERTAIN, n_theta=8),
        "ShortSim": lambda: tuning.short_sim(FEEDBACK, t_end=0.05),
        "SampledLoopResult": lambda: analysis.sampled_loop(PRESETS["weak-noise"], estimator="direct",
                                                           n_phases=4, periodic=False),
        "SampledRegionResult": lambda: analysis.sampled_region(
            PRESETS["weak-noise-fast"], estimator="direct", k_x=np.geomspace(1.0, 3e4, 5),
            k_I=np.geomspace(1e-2, 1e14, 5), n_phases=2, refine=False),
        "PaperLoopPrediction": lambda: validate.paper_estimator_bias(FEEDBACK),
        "Tradeoff": lambda: design.tradeoff(  # 6 candidates: k_x = 10 N/m, Ts from 10 us
            replace(PRESETS["weak-noise-quiet"], spec=Spec(k_x_min=10.0, k_x_max=10.0, Ts_min=1e-5)),
            "D_eta", values=[1e-12, 1e-10], estimators=("kalman",), feedforward=(True,)),
    }


def _plottable():
    found = {}
    for name in PUBLIC:
        mod = importlib.import_module(name)
        for attr in dir(mod):
            obj = getattr(mod, attr)
            if (inspect.isclass(obj) and callable(getattr(obj, "plot", None))
                    and obj.__module__.startswith("nanofb")):
                found[obj.__name__] = obj
    return found


@pytest.fixture(scope="module")
def results():
    return {name: build() for name, build in _builders().items()}


def test_every_plottable_result_class_is_covered():
    assert set(_plottable()) == set(_builders()), "add a builder for the new result class"


@pytest.mark.parametrize("name", sorted(_builders()))
def test_plot_takes_ax_and_returns_the_handle(results, name):
    obj = results[name]
    assert "ax" in inspect.signature(obj.plot).parameters
    h = obj.plot()
    assert isinstance(h, PlotHandle) and h.lines and all(h.lines.values())
    fig, ax = plt.subplots()
    h2 = obj.plot(ax=ax)
    assert isinstance(h2, PlotHandle) and h2.figure is fig and ax in h2.axes_list
    assert all(a.figure is fig for a in h2.axes_list)
    plt.close("all")


def test_sim_plot_panels_into_given_axes(results):
    res = results["SimResult"]
    fig, axes = plt.subplots(2, 1)
    h = res.plot(ax=axes, panels=("x", "u"))
    assert list(h.axes) == list(axes) and "u - x*" in axes[1].get_ylabel()
    with pytest.raises(ValueError, match="2 Axes for 3 panels"):
        res.plot(ax=axes)
    with pytest.raises(ValueError, match="unknown"):
        res.plot(panels=("nope",))
    plt.close("all")


@pytest.mark.parametrize("name", sorted(_builders()))
def test_results_render_html(results, name):
    text = results[name]._repr_html_()
    assert text.startswith("<div") and text.rstrip().endswith("</div>")
    assert "<script" not in text


def test_check_html_is_the_coloured_table_and_escapes(results):
    text = results["CheckResult"]._repr_html_()
    assert 'data-condition="kI_nominal"' in text and "Eq. (15), Sec. IV.B" in text
    bad = replace(results["CheckResult"], design="<b>x</b>")
    assert "<b>x</b>" not in bad._repr_html_() and "&lt;b&gt;x&lt;/b&gt;" in bad._repr_html_()


# ---------------------------------------------------------------- units
def test_tables_use_the_design_file_units():
    table = check_design(UNCERTAIN).table()
    lines = [line for line in table.splitlines()[2:] if line.strip() and not line.startswith("design")]
    rows = {line.split()[0]: line for line in lines}
    assert " nN**2*s " in rows["weak_noise_velocity"] and " N/(m*s) " in rows["kI_nominal"]
    assert " nm " in rows["filter_dc_gain"] and " nN " in rows["sampled_lattice_feedforward"]
    c = check_design(UNCERTAIN)["filter_dc_gain"]
    lhs_nm = float(rows["filter_dc_gain"].split()[1])
    assert lhs_nm == pytest.approx(Q_(c.lhs, c.unit).to("nm").magnitude, rel=5e-3)  # SI in JSON, nm shown
    assert "travel 60 nm" in table
    assert "N/(m s)" not in table


def test_json_stays_si():
    d = json.loads(check_design(FEEDBACK).to_json())
    assert {c["unit"] for c in d["conditions"]} <= {"1/s", "N**2*s", "N/(m*s)", "N/m", "m", "N", "1"}


def test_pint_quantities_are_converted_with_a_dimension_check():
    d = FEEDBACK.with_gains(k_x=Q_(50, "N/m"), k_I=Q_(2, "nN/(nm*s)"), T=Q_(50, "ms"))
    assert (d.controller.k_x, d.controller.k_I, d.controller.T) == (50.0, 2.0, 0.05)
    assert Plant(**{**FEEDBACK.plant.__dict__, "a": Q_(2.5, "angstrom")}).a == pytest.approx(0.25, rel=1e-15)
    with pytest.raises(DesignError, match=r"controller\.k_x: wrong dimension"):
        FEEDBACK.with_gains(k_x=Q_(50, "nN"))
    with pytest.raises(DesignError, match="real number"):
        FEEDBACK.with_gains(k_x=Q_(1j, "N/m"))
    assert check_design(FEEDBACK, travel=Q_(0.06, "um")).travel == pytest.approx(60e-9)


def test_simulate_takes_quantities_of_time():
    from nanofb.sim import simulate

    a = simulate(FEEDBACK, t_end=Q_(20, "ms"), Ts=Q_(1, "ms"), n_paths=1, progress=False)
    b = simulate(FEEDBACK, t_end=0.02, Ts=1e-3, n_paths=1, progress=False)
    np.testing.assert_array_equal(a.ds.x.values, b.ds.x.values)
    with pytest.raises(DesignError, match="t_end: wrong dimension"):
        simulate(FEEDBACK, t_end=Q_(1, "nm"), n_paths=1, progress=False)


# ---------------------------------------------------------------- small ones
def test_junit_suite_is_named_after_the_command_and_keeps_dots():
    res = check_design(replace(FEEDBACK, name="mine.v2"))
    suite = ET.fromstring(res.to_junit_xml(command="validate").split("?>", 1)[1])
    assert suite.get("name") == "nanofb validate mine.v2"
    assert {c.get("classname") for c in suite} == {"nanofb.validate.mine_v2"}
    assert ET.fromstring(res.to_junit_xml().split("?>", 1)[1]).get("name") == "nanofb check mine.v2"


def test_assert_design_ok_hides_its_frame():
    src = inspect.getsource(assert_design_ok)
    assert "__tracebackhide__ = True" in src
    with pytest.raises(AssertionError) as info:
        assert_design_ok(FEEDBACK)
    assert "N/(m*s)" in str(info.value) or " nm " in str(info.value)


def test_paper_numbers_beside_the_labels():
    assert cite("Filtering condition") == "Filtering condition (Eq. (11), Sec. IV.A)"
    assert cite("nanofb: docs/conditions.md#x") == "nanofb: docs/conditions.md#x"
    from nanofb.check._conditions import _EXPR_CONDITIONS

    for _, _, _, source, _, _ in _EXPR_CONDITIONS:
        assert source.startswith("nanofb:") or source in PAPER_NUMBERS, source


def test_messages_carry_no_numpy_reprs():
    from nanofb.sim import simulate

    summary = simulate(FEEDBACK, t_end=0.02, n_paths=1, progress=False).summary()
    text = json.dumps(summary)
    assert "np.float64" not in text and "(0.01, 0.02) s" in summary["stationary"]["error"]


def test_scheme_help_lists_the_registries_without_loading_numba(capsys):
    from nanofb.sim import CONTROLLERS, FRICTION_LAWS, SCHEMES

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for name in (*SCHEMES, *CONTROLLERS, *FRICTION_LAWS):
        assert name in out.replace("- ", "-"), name
    code = "import sys; from nanofb.cli import build_parser; build_parser(); print('numba' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.stdout.strip() == "False"


def test_validate_json_has_no_margin_or_travel():
    from nanofb.validate import ValidationResult

    res = ValidationResult(check=CheckResult("d", (), 1.0, 1e-9), runs=[], corners=0)
    d = res.to_dict()
    assert "margin" not in d and "travel" not in d and d["corners"] == 0
    assert "nanofb validate d" in res.to_junit_xml()
    html = res._repr_html_()
    assert "nanofb validate: d (VALIDATED against the spec" in html and "corner" not in html  # no box


def test_design_toml_in_the_netcdf_provenance(tmp_path):
    from nanofb.sim import SimResult, simulate

    res = simulate(UNCERTAIN, t_end=0.01, n_paths=2, progress=False)
    res.to_netcdf(tmp_path / "r.nc")
    back = SimResult.from_netcdf(tmp_path / "r.nc")
    a = back.ds.attrs
    assert a["Conventions"] == "CF-1.10" and a["nanofb_version"] and a["scheme"] == "exponential"
    assert loads_design(a["design_toml"]) == UNCERTAIN and int(a["seed"]) == 0
    assert "None" not in [str(v) for v in a.values()] and "step_v_floor" not in a
    for name, var in back.ds.data_vars.items():
        assert "long_name" in var.attrs, name
        if var.dtype.kind in "fi":
            assert "units" in var.attrs, name
    assert back.ds["time"].attrs["units"] == "s"
    assert back.ds["status_code"].attrs["flag_meanings"].split()[0] == "ok"


# ---------------------------------------------------------------- widgets
def test_guarded_callback_shows_the_traceback_in_the_output_area():
    import ipywidgets as w

    from nanofb.tuning import guarded_callback

    out, status, seen = w.Output(), w.HTML(), []

    def broken(change):
        raise RuntimeError(f"boom {change}")

    guarded_callback(broken, output=out, status=status, on_error=seen.append)({"new": 1})
    text = "".join(o["text"] for o in out.outputs)
    assert "Traceback" in text and "RuntimeError: boom" in text and "broken" in text
    assert "RuntimeError: boom" in status.value and "nanofb-error" in status.value
    assert isinstance(seen[0], RuntimeError)
    assert guarded_callback(lambda x: x + 1, output=out)(1) == 2


def test_tuner_callback_errors_reach_the_notebook(monkeypatch):
    from nanofb.tuning import GainTuner, RegionGrid

    tuner = GainTuner("paper-feedback", grid=RegionGrid(n=5), live_sim=False, progress=False)

    def fail():
        raise KeyError("planted")  # a bug: not one of the errors a panel reports itself

    monkeypatch.setattr(tuner, "_update_check", fail)
    tuner.sliders["k_x"].value = 7.0  # the observer runs refresh(), which calls the planted failure
    assert isinstance(tuner.last_error, KeyError)
    assert "KeyError: 'planted'" in "".join(o["text"] for o in tuner.errors.outputs)
    assert "planted" in tuner.status.value
    assert math.isclose(tuner.design.controller.k_x, 7.0)
