"""Sampled-loop margins as ``[spec]`` items (issue 21): the margins against independent references,
the check rows, the design screen, and the keys' parsing and round trip."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from nanofb import PRESETS
from nanofb._design_file import design_to_toml, loads_design
from nanofb._params import DesignError, Spec
from nanofb._presets import example_toml
from nanofb.check import check_design, loop_margins, margin_conditions, sampled_margins
from nanofb.cli import main
from nanofb.design._screen import Candidate, predict

# L(z) = K (z + 0.5) / ((z - 1)(z - 0.3)): an integrator, a real zero; numerator and denominator
NUM, DEN, K = np.array([1.0, 0.5]), np.polymul([1.0, -1.0], [1.0, -0.3]), 0.2


def _ss(num: np.ndarray, den: np.ndarray, k: float) -> tuple[np.ndarray, ...]:
    """Controllable canonical form of ``k num/den`` (``den`` monic, ``deg num < deg den``)."""
    n = den.size - 1
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, n - num.size:] = k * num
    return A, B, C


def _L(theta: float | np.ndarray) -> np.ndarray:
    z = np.exp(1j * np.asarray(theta))
    return K * np.polyval(NUM, z) / np.polyval(DEN, z)


def test_margins_of_an_integrating_loop_match_numpy_and_brent():
    m = loop_margins(*_ss(NUM, DEN, K))
    # independent: the polynomials on the unit circle, crossings by brentq on a bracket seen on a grid
    th = np.linspace(1e-6, math.pi - 1e-9, 20001)
    i = np.nonzero(np.diff(np.sign(_L(th).imag)))[0]
    roots = [brentq(lambda t: _L(t).imag, th[a], th[a + 1], xtol=1e-15) for a in i] + [math.pi]
    ks = [-1.0 / _L(t).real for t in roots if _L(t).real < 0]
    assert len(ks) == 2 and min(ks) > 1.0  # a crossing inside (0, pi) and z = -1
    k_up = min(ks)
    j = np.nonzero(np.diff(np.sign(np.abs(_L(th)) - 1.0)))[0]
    (tc,) = [brentq(lambda t: abs(_L(t)) - 1.0, th[a], th[a + 1], xtol=1e-15) for a in j]
    pm = 180.0 - abs(math.degrees(np.angle(_L(tc))))
    alpha = 1.0 / np.max(np.abs(1.0 / (1.0 + _L(th)) - 0.5))
    assert m.stable
    assert m.gain_margin == pytest.approx(20 * math.log10(k_up), rel=1e-12)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    assert m.disk_margin == pytest.approx(alpha, rel=1e-6)  # the grid's peak, 20001 points
    # the gain margin is where the closed loop's pole leaves the unit circle: k_up K by eigenvalues
    A, B, C = _ss(NUM, DEN, K)
    rho = [np.max(np.abs(np.linalg.eigvals(A - g * B @ C))) for g in (0.999 * k_up, 1.001 * k_up)]
    assert rho[0] < 1.0 < rho[1]


def test_lower_and_upper_gain_margin_of_an_unstable_plant_closed_form():
    # L = 1/(z - 1.5): the closed-loop pole 1.5 - k is inside for 0.5 < k < 2.5; GM = min(2.5, 1/0.5)
    m = loop_margins([[1.5]], [[1.0]], [[1.0]])
    assert m.gain_margin == pytest.approx(20 * math.log10(2.0), rel=1e-12)
    # |L| = 1 where cos(theta) = 0.75; PM = |arg(-L)| there
    z = complex(0.75, math.sqrt(1 - 0.75**2))
    assert m.phase_margin == pytest.approx(abs(math.degrees(np.angle(-1.0 / (z - 1.5)))), rel=1e-9)
    # |S - 1/2| = |0.5 z - 1.25|/|z - 0.5| peaks at z = 1: 1.5, alpha = 2/3
    assert m.disk_margin == pytest.approx(2.0 / 3.0, rel=1e-9)
    assert loop_margins([[1.5]], [[1.0]], [[3.0]]) == loop_margins([[1.5]], [[1.0]], [[0.2]])  # unstable
    assert not loop_margins([[1.5]], [[1.0]], [[3.0]]).stable


def _design(**spec: float):
    d = PRESETS["paper-feedback"]
    return replace(d, plant=replace(d.plant, F_f2=0.0),
                   controller=replace(d.controller, estimator="direct", k_x=3.0),
                   spec=Spec(**spec))


def test_sampled_margins_agree_with_python_control_on_the_loop_transfer():
    control = pytest.importorskip("control")
    from nanofb.analysis import loop_transfer

    d = _design()
    (m,) = sampled_margins(d)  # no lattice: one phase
    L = loop_transfer(d, "direct")
    gm, pm, *_ = control.stability_margins(L, method="frd")  # its polynomial method warns here
    dm, _, _ = control.disk_margins(L, np.geomspace(1e-10, math.pi, 20001) / L.dt)
    assert m.gain_margin == pytest.approx(20 * math.log10(gm), rel=1e-7)
    assert m.phase_margin == pytest.approx(pm, rel=1e-7)
    assert m.disk_margin == pytest.approx(dm, rel=1e-6)


def test_check_rows_flip_where_the_threshold_crosses_the_margin():
    (m,) = sampled_margins(_design())
    for name, unit in (("gain_margin", "dB"), ("phase_margin", "deg"), ("disk_margin", "1")):
        got = m.value(name)
        for factor, passed in ((0.99, True), (1.01, False)):
            (row,) = margin_conditions(_design(**{f"{name}_min": factor * got}))
            assert (row.name, row.passed, row.unit, row.relation) == (f"sampled_{name}", passed, unit, "<")
            assert row.rhs == pytest.approx(got, rel=1e-12) and row.ratio == pytest.approx(factor, rel=1e-12)
            assert row.source == "nanofb: docs/conditions.md#sampled-margins"
    assert margin_conditions(_design()) == ()  # not set: not judged
    names = check_design(_design(gain_margin_min=1.0, disk_margin_min=0.1)).names()
    assert [n for n in names if "margin" in n] == ["sampled_gain_margin", "sampled_disk_margin"]


def test_screen_judges_the_margins_it_is_asked_for():
    d = _design()
    c = d.controller
    p = predict(d, Candidate("direct", c.feedforward, c.sample_period, c.k_x, c.k_I))
    (m,) = sampled_margins(p.loop)
    base = p.ratios(d.spec, d)
    assert "phase_margin" not in base
    spec = Spec(phase_margin_min=2.0 * m.phase_margin)
    r = p.ratios(spec, d)
    assert r["phase_margin"] == pytest.approx(2.0, rel=1e-12) and p.score(spec, d) >= 2.0


def test_margin_keys_round_trip_and_bad_input_is_one_line(tmp_path, capsys):
    d = _design(gain_margin_min=6.0, phase_margin_min=30.0, disk_margin_min=0.5)
    for text in (design_to_toml(d), example_toml(d)):
        assert loads_design(text).spec == d.spec
    good = design_to_toml(d)
    for line, problem in (('phase_margin_min = "abc"', "cannot parse"),
                          ('phase_margin_min = "-30 deg"', "must be > 0"),
                          ('phase_margin_min = "30"', "expected an angle"),
                          ('gain_margin_min = "2"', "expected a level in dB"),
                          ('gain_margin_min = "6 Np"', "expected a level in dB"),
                          ('disk_margin_min = "3"', "range")):
        key = line.split(" = ")[0]
        text = "\n".join(line if ln.startswith(key) else ln for ln in good.splitlines())
        with pytest.raises(DesignError, match=f"spec.{key}"):
            loads_design(text)
        path = tmp_path / "bad.toml"
        path.write_text(text)
        assert main(["check", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"spec.{key}" in err and problem in err, err
