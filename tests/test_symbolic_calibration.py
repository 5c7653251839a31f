"""Calibration limits in closed form (nanofb.symbolic._calibration) against hand derivations, the
frozen-phase sampled analysis, the check table and ``design --validate``."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import pytest
import sympy as sp

from nanofb import PRESETS
from nanofb._params import Uncertainty
from nanofb.analysis import sampled_loop
from nanofb.check import check_design
from nanofb.cli import main
from nanofb.symbolic import SYMBOLS, calibration_exprs, calibration_limits

S = SYMBOLS


def _quiet(**ctrl):
    """The validated weak-noise-quiet design (kalman, feed-forward on, k_x = 100, k_I = 10100, Ts = 10 us)."""
    d = PRESETS["weak-noise-quiet"]
    c = dict(k_x=100.0, k_I=10100.0, Ts=1e-5, estimator="kalman", feedforward=True) | ctrl
    return replace(d, controller=replace(d.controller, **c))


def _F(d):
    p = d.plant
    return p.F_f0 + p.F_f1 * math.log(d.motion.v_star / p.v_1)


def test_the_estimate_carries_delta_times_the_spring_force():
    ex = calibration_exprs()
    x, F = sp.Symbol("x", real=True), sp.Symbol("F_mean", real=True)
    eps = sp.Symbol("eps_kc", real=True)
    Dk = eps * S["k_c"]
    by_hand = -Dk * (F + S["F_f2"] * sp.sin(2 * sp.pi * x / S["a"])) / (S["k_c"] * (S["k_c"] + Dk))
    assert sp.simplify(ex["offset"] - by_hand) == 0


def test_static_limit_is_k_c_over_the_lattice_stiffness_plus_k_c():
    d = _quiet()
    p = d.plant
    K_L = 2 * math.pi * p.F_f2 / p.a
    lim = calibration_limits(d.values(), feedforward=True, travel=5.0)
    assert lim.kc_by["static"] == pytest.approx(p.k_c / (K_L + p.k_c), rel=1e-9)  # negative side binds
    assert lim.kc_by["static"] == pytest.approx(p.k_c * p.a / (2 * math.pi * p.F_f2), rel=0.01)  # 0.27 %
    assert 100 * lim.kc_by["static"] == pytest.approx(0.2646, abs=1e-4)


def test_loop_stiffness_and_estimator_loop_limits_by_hand():
    # feed-forward on, eps < 0 at cos = -1: |eps| < 1/(1 + K_L/k_c + K_L^2/(k_c K)), K = k_c + k_x
    d = _quiet()
    p, c = d.plant, d.controller
    K_L, K = 2 * math.pi * p.F_f2 / p.a, p.k_c + c.k_x
    lim = calibration_limits(d.values(), feedforward=True, travel=5.0)
    assert lim.kc_low == pytest.approx(1 / (1 + K_L / p.k_c + K_L**2 / (p.k_c * K)), rel=1e-6)
    assert lim.kc_binding == "stiffness"
    kappa_s = c.k_x + c.k_I * c.Ts / 2
    assert lim.kc_by["estimator_loop"] == pytest.approx(p.k_c / (K_L + kappa_s), rel=1e-9)
    # without feed-forward, a Prandtl-Tomlinson-stiff loop: |eps| < (K - K_L)/(K + K_L k_x/k_c)
    weak = replace(d, plant=replace(p, F_f2=1.5))
    K_L = 2 * math.pi * 1.5 / p.a
    lim = calibration_limits(weak.values(), feedforward=False, travel=5.0)
    assert lim.kc_by["stiffness"] == pytest.approx((K - K_L) / (K + K_L * c.k_x / p.k_c), rel=1e-6)
    assert lim.kc_by["estimator_loop"] == pytest.approx(p.k_c / kappa_s, rel=1e-9)
    # and a loop too soft for the lattice without feed-forward tolerates nothing
    assert calibration_limits(d.values(), feedforward=False, travel=5.0).kc_rel == 0.0


def test_the_frozen_phase_sampled_loop_turns_unstable_at_the_stiffness_limit():
    """An independent reference: the linearized sampled loop of the direct estimator on the true plant
    (nanofb.analysis.sampled_loop, frozen lattice phases) crosses rho = 1 within 10 % of the limit."""
    d = _quiet(estimator="direct")
    lim = calibration_limits(d.values(), feedforward=True, travel=5.0).kc_low
    rho = {f: sampled_loop(replace(d, uncertainty=Uncertainty(Dk_c=-f * lim)), estimator="direct",
                           feedforward=True, n_phases=16, periodic=False, covariance=False).spectral_radius
           for f in (0.9, 1.1)}
    assert rho[0.9] < 1.0 < rho[1.1]


def test_offset_and_feedforward_phase_by_hand():
    d = _quiet()
    p, c = d.plant, d.controller
    F = _F(d)
    lim = calibration_limits(d.values(), feedforward=True, travel=5.0, mean_error_max=p.a / 4)
    r = (p.a / 4) * p.k_c / F  # |eps| F/(k_c (1 + eps)) = a/4 on the negative side
    assert lim.kc_by["offset"] == pytest.approx(r / (1 + r), rel=1e-9)
    K_L, K = 2 * math.pi * p.F_f2 / p.a, p.k_c + c.k_x
    turn = 2 * math.asin(K / (2 * K_L))  # 2 K_L sin(turn/2) = K
    D = turn * p.a * p.k_c / (2 * math.pi * F)
    assert lim.kc_by["feedforward_phase"] == pytest.approx(D / (1 + D), rel=1e-9)


def test_check_reports_the_calibration_conditions():
    d = replace(_quiet(), uncertainty=Uncertainty(Dk_c=0.01))
    res = check_design(d)
    kc, off = res["calibration_k_c"], res["calibration_offset"]
    assert not kc.passed and kc.lhs == pytest.approx(0.01)
    assert kc.rhs == pytest.approx(calibration_limits(d.values(), feedforward=True, travel=1.0).kc_rel)
    assert not off.passed and off.lhs == pytest.approx(0.01 * _F(d) / 0.99 * 1e-9, rel=1e-9)  # SI: m
    assert off.rhs == pytest.approx(d.plant.a / 4 * 1e-9)
    ok = check_design(replace(_quiet(), uncertainty=Uncertainty(Dk_c=1e-4)))
    assert ok["calibration_k_c"].passed and ok["calibration_offset"].passed
    assert "calibration_k_c" not in check_design(_quiet()).names()


def test_design_validate_refuses_a_1_percent_k_c_box_in_numbers(tmp_path, capsys):
    src = tmp_path / "wnq.toml"
    example = Path(__file__).parents[1] / "examples" / "weak-noise-quiet-design.toml"
    box = '\n[uncertainty]\nDk_c = "0.01 N/m"\n'
    src.write_text(example.read_text(encoding="utf-8") + box, encoding="utf-8")
    t0 = time.perf_counter()
    rc = main(["design", str(src), "--validate", "--no-progress", "-o", str(tmp_path / "out.toml")])
    wall = time.perf_counter() - t0
    out = capsys.readouterr().out
    assert rc == 1 and wall < 30.0
    assert "NOT validated" in out and "needs |Dk_c|/k_c <= 0.118 %" in out and "not simulated" in out
