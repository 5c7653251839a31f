"""``nanofb.design.tradeoff`` and ``nanofb design --tradeoff``: each point is the screen's prediction.

Small search boxes keep it cheap: ``k_x = 10 N/m`` and ``Ts_min = 10 us`` leave 6 candidates per
estimator and feed-forward choice (coarse grid: ``Ts`` 0.01, 0.1, 1 ms; two slow-pole rates).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import matplotlib
import pint
import pytest

from nanofb import PRESETS, DesignError
from nanofb._params import Spec
from nanofb.cli import main
from nanofb.cli._design import TRADEOFF_QUANTITIES
from nanofb.design import QUANTITIES, tradeoff
from nanofb.design._screen import predict

matplotlib.use("Agg")

SPEC = Spec(k_x_min=10.0, k_x_max=10.0, Ts_min=1e-5)


@pytest.fixture(scope="module")
def design():
    return replace(PRESETS["weak-noise-quiet"], spec=SPEC)


@pytest.fixture(scope="module")
def result(design):
    return tradeoff(design, "D_eta", values=[1e-14, 1e-12, 1e-10, 1e-8], feedforward=(True,))


def test_each_point_is_the_screens_prediction(design, result):
    """The reported best candidate, predicted again at one value, gives the point exactly."""
    nominal = design.nominal()
    for p in result.points:
        if p.value != 1e-10:
            continue
        again = predict(nominal, p.sigma_candidate)
        assert p.sigma_x == again.sigma_x(D_eta=1e-10)  # exact: same formula, same numbers
        assert p.score == again.score(SPEC, nominal, D_eta=1e-10)
        assert p.slip_index == predict(nominal, p.slip_candidate).slip_index
    h = result.plot()
    for line, (_, pts) in zip(h.lines["sigma_x"], result.series().items(), strict=True):
        assert list(line.get_ydata()) == [p.sigma_x for p in pts]  # the plotted points are the table's


def test_best_sigma_is_monotone_in_D_eta(result):
    """sigma_x^2 = D_xi p_xi + D_eta p_eta (p_eta >= 0) per candidate: the minimum cannot decrease."""
    for (_, _), pts in result.series().items():
        sig = [p.sigma_x for p in pts]
        assert all(math.isfinite(s) for s in sig)
        assert all(b >= a for a, b in zip(sig, sig[1:], strict=False)), sig


def test_retuned_direct_equals_the_closed_form(design, result):
    """``direct`` has no noise model: screening again at each D_eta changes nothing (1e-12 relative)."""
    r = tradeoff(design, "D_eta", values=[1e-12, 1e-8], estimators=("direct",), feedforward=(True,),
                 retune=True)
    fixed = {p.value: p for p in result.points if p.estimator == "direct"}
    for p in r.points:
        assert p.sigma_x == pytest.approx(fixed[p.value].sigma_x, rel=1e-12)
        assert p.sigma_candidate == fixed[p.value].sigma_candidate


def test_validated_points_are_marked(design):
    """A simulated design is marked at its own D_eta with its measured sigma_x bound and index."""
    from types import SimpleNamespace as NS

    conds = [NS(name="sigma_x", lhs=2e-14), NS(name="no_stick_slip", lhs=1.01)]  # sigma_x bound in m
    search = NS(design=design, validated=True, validation=NS(check=NS(conditions=conds)))
    r = tradeoff(design, "D_eta", values=[1e-12], estimators=("kalman",), feedforward=(True,),
                 validated=search)
    (v,) = r.validated
    assert (v.value, v.sigma_x, v.slip_index, v.validated) == (design.plant.D_eta, 2e-5, 1.01, True)
    h = r.plot()
    assert list(h.lines["validated"][0].get_xdata()) == [design.plant.D_eta]
    assert "VALIDATED" in r.table()


def test_spec_lines_are_drawn_at_the_spec(design, result):
    h = result.plot()
    assert list(h.lines["spec"][0].get_ydata()) == [SPEC.sigma_x_limit(design)] * 2
    assert list(h.lines["threshold"][0].get_ydata()) == [SPEC.stick_slip_threshold] * 2
    assert list(h.lines["own"][0].get_xdata()) == [design.plant.D_eta] * 2
    assert "D_eta" in result.table() and result.to_dict()["rows"][0]["D_eta"] == 1e-14


def test_calibration_limit_rules_candidates_out(design):
    """Dk_c: candidates whose closed-form limit is below the value are dropped; all of them at 100 %."""
    r = tradeoff(design, "Dk_c", values=[1e-6, 1.0], estimators=("direct",), feedforward=(True,))
    lo, hi = r.points
    assert lo.ruled_out < lo.candidates and math.isfinite(lo.sigma_x)
    assert hi.ruled_out == hi.candidates and math.isnan(hi.sigma_x) and hi.sigma_candidate is None


def test_Ts_points_are_predictions_at_that_period(design):
    r = tradeoff(design, "Ts", values=[1e-5, 3e-5], estimators=("kalman",), feedforward=(True,))
    for p in r.points:
        assert p.sigma_candidate.Ts == p.value and p.candidates == 2
        assert p.sigma_x == predict(design.nominal(), p.sigma_candidate).sigma_x()


def test_bad_quantity_is_one_line(design):
    with pytest.raises(DesignError) as exc:
        tradeoff(design, "D_zeta")
    assert str(exc.value).startswith("quantity: unknown 'D_zeta'") and "\n" not in str(exc.value)
    with pytest.raises(DesignError, match="values: need finite"):
        tradeoff(design, "D_eta", values=[-1.0])
    Q_ = pint.UnitRegistry().Quantity
    with pytest.raises(DesignError, match="values: wrong dimension"):
        tradeoff(design, "D_eta", values=[Q_(1.0, "K")])
    assert set(TRADEOFF_QUANTITIES) == set(QUANTITIES)  # the CLI's list (no numba at --help) is the library's


def test_cli_writes_plot_csv_json(design, tmp_path, capsys):
    from nanofb._design_file import dump_design

    src = tmp_path / "d.toml"  # Ts_min = 0.1 ms: 16 candidates (none meets the hold item: nan rows)
    dump_design(replace(design, spec=replace(SPEC, Ts_min=1e-4)), str(src))
    out = tmp_path / "tr.png"
    args = ["design", str(src), "--tradeoff", str(out), "--tradeoff-quantity", "D_eta", "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert f"trade-off written to {out}" in text
    doc = json.loads((tmp_path / "tr.json").read_text())
    assert doc["quantity"] == "D_eta" and len(doc["rows"]) == 4 * len(doc["values"])
    assert (tmp_path / "tr.csv").read_text().startswith("D_eta,estimator,feedforward,sigma_x_nm")
    assert out.stat().st_size > 1000
    assert main(["design", str(src), "--tradeoff", str(out), "--tradeoff-quantity", "D_zeta"]) == 2
    assert "--tradeoff-quantity: unknown 'D_zeta'" in capsys.readouterr().err
