"""The robust design search on a room-temperature instrument (issue 20).

The ``room-temperature`` preset against its sources' closed forms (SI), and the check that prunes
the search: a candidate's loop structure must survive the calibration box in closed form (the
lattice error over the scan rules the feed-forward out; the k_c error bounds the loop stiffness
from above, Prandtl-Tomlinson on the stiffest true lattice from below). The design the search
wrote (``examples/room-temperature-design.toml``) passes the check; its simulated validation is
measured in ``benchmarks/bench_design_room.py`` (36 s: not a suite test).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from nanofb import PRESETS, load_design
from nanofb.check import FEEDFORWARD_CONDITIONS, check_design
from nanofb.design import spec_limits
from nanofb.design._limits import gate_failures
from nanofb.design._screen import Candidate

K_B_SI = 1.380649e-23  # J/K
ROOM = PRESETS["room-temperature"]


def test_the_preset_is_the_instrument_its_sources_describe():
    p, u = ROOM.plant, ROOM.uncertainty
    eta = 2 * math.pi * p.F_f2 / (p.a * p.k_c)
    assert 3.0 <= eta <= 10.0 and ROOM.motion.v_star >= 10.0
    assert p.friction == "linear" and p.temperature == 300.0
    # fluctuation-dissipation at v*, in SI: D_xi = 2 k_B T F_f1/v*  (N**2 s -> nN**2 s: 1e18)
    D_si = 2 * K_B_SI * 300.0 * (p.F_f1 * 1e-9) / (ROOM.motion.v_star * 1e-9)
    assert p.D_xi == pytest.approx(D_si * 1e18, rel=1e-12)
    # a 100 fm/Hz**0.5 deflection noise at k_c = 1 N/m: D_eta = (k_c ASD)**2 / 2
    asd_force = 1.0 * 100e-15  # N/Hz**0.5
    assert p.D_eta == pytest.approx(asd_force**2 / 2 * 1e18, rel=1e-12)
    assert abs(u.Dk_c) / p.k_c == pytest.approx(0.05)
    assert abs(u.Da) / p.a == pytest.approx(0.01)
    assert abs(u.DF_f2) / p.F_f2 == pytest.approx(0.1) and abs(u.DF_f1) / p.F_f1 == pytest.approx(0.1)


def test_the_lattice_error_over_the_scan_rules_the_feed_forward_out():
    spec = ROOM.spec_or_default
    p, da = ROOM.plant, abs(ROOM.uncertainty.Da)
    # the travel over which Da turns the feed-forward's phase by 1 rad, a (a - |Da|)/(2 pi |Da|)
    one_rad = p.a * (p.a - da) / (2 * math.pi * da)
    assert spec.scan_length_limit(ROOM) == pytest.approx(20 * p.a) and 20 * p.a > one_rad
    for kx in (5.0, 10.0):
        fails = gate_failures(ROOM, spec, Candidate("direct", True, 1e-5, kx, 20 * (1 + kx)))
        assert any(f.startswith("lattice_mismatch_travel") for f in fails)
        assert gate_failures(ROOM, spec, Candidate("direct", False, 1e-5, kx, 20 * (1 + kx))) == ()


def test_the_calibration_box_bounds_the_loop_stiffness_on_both_sides():
    spec = ROOM.spec_or_default
    p, u = ROOM.plant, ROOM.uncertainty

    def fails(kx: float) -> tuple[str, ...]:
        return gate_failures(ROOM, spec, Candidate("kalman", False, 1e-5, kx, 20 * (1 + kx)))

    # below: Prandtl-Tomlinson on the stiffest true lattice, k_c + k_x > 2 pi (F_f2 + |DF_f2|)/(a - |Da|)
    stiffest = 2 * math.pi * (p.F_f2 + abs(u.DF_f2)) / (p.a - abs(u.Da))
    assert any(f.startswith("calibration_lattice") for f in fails(0.9 * stiffest - p.k_c))
    assert not any(f.startswith("calibration_lattice") for f in fails(1.1 * stiffest - p.k_c))
    # above: the estimate's k_c error times the loop's stiffness (about |Dk_c|/k_c (k_c + k_x)/k_c < 1)
    assert any(f.startswith("calibration_k_c") for f in fails(100.0))
    assert fails(10.0) == ()


def test_a_design_without_feed_forward_is_not_judged_by_the_feed_forward_rows():
    d = load_design("examples/room-temperature-design.toml")
    r = check_design(d)
    assert r.all_passed
    assert not set(FEEDFORWARD_CONDITIONS) & set(r.names())
    assert r.travel == pytest.approx(20 * d.plant.a * 1e-9)  # the spec's scan length
    on = check_design(replace(d, controller=replace(d.controller, feedforward=True)))
    assert set(FEEDFORWARD_CONDITIONS) <= set(on.names())


def test_the_limit_analysis_finds_the_robust_structure():
    r = spec_limits(ROOM)
    assert r.feasible and not r.best.feedforward
    assert gate_failures(ROOM, ROOM.spec_or_default, r.best) == ()


def test_the_screen_predicts_the_simulated_spread_with_the_lattice_within_its_linearization_error():
    """The room-temperature design (friction linear: exact in v) on its lattice: the frozen-phase
    dlyap variance, averaged over the phases the sliding tip visits, against a 16-path simulation.

    Two derived allowances beside 3 standard errors:

    * the linearization: the spread sigma of x about the lattice orbit averages the lattice
      stiffness K cos(theta), K = 2 pi F_f2/a, to K cos(theta) exp(-q**2/2), q = 2 pi sigma/a; the
      variance, ~1/(k + K cos theta) with k = k_c + k_x, moves by at most K (1 - exp(-q**2/2))/(k - K);
    * the frozen phase: averaging over frozen phases is exact for loop modes much faster than the
      lattice passage a/v*; a mode as slow as the passage (here the integral's, 1/100 s against
      10 ms) sees the phase-averaged stiffness instead, and for a stiffness-limited variance the
      mean over theta of 1/(k + K cos theta), 1/sqrt(k**2 - K**2), becomes 1/k: lower by the factor
      sqrt(1 - (K/k)**2). (Measured: without the lattice the two agree within 2.5 SE; thermal noise
      alone on the lattice, the simulation is 6.9 % below the frozen-phase mean, the factor is 0.939.)
    """
    import numpy as np

    from nanofb.analysis import sampled_loop
    from nanofb.sim import simulate

    d = load_design("examples/room-temperature-design.toml").nominal()
    c = d.controller
    r = sampled_loop(d, estimator=c.estimator, feedforward=c.feedforward, n_phases=8, periodic=False,
                     covariance=True)
    assert r.stable
    pred = float(np.mean(r.sigma_x_frozen**2))
    res = simulate(d, t_end=0.4, n_paths=16, seed=5, progress=False, save_every=10 * c.sample_period)
    assert res.status_counts() == {"ok": 16}
    st = res.stationary((0.1, 0.4))
    var, se = st["var_x_nm2"], st["var_x_se_nm2"]
    p = d.plant
    K, k = 2 * math.pi * p.F_f2 / p.a, p.k_c + c.k_x
    q = 2 * math.pi * math.sqrt(pred) / p.a
    lin = K * (1 - math.exp(-q * q / 2)) / (k - K)
    narrowing = math.sqrt(1 - (K / k) ** 2)
    assert narrowing < 0.95  # the lattice matters here: a frozen-lattice error would show
    assert pred * narrowing * (1 - lin) - 3 * se < var < pred * (1 + lin) + 3 * se


def test_validate_refuses_a_box_the_calibration_limit_rules_out_without_simulating_it():
    """The issue's case: the validated weak-noise-quiet design with a 1 % k_c box (the closed form
    needs <= 0.118 %) ran for over 15 min of diverging corners; now only the nominal plant runs."""
    from nanofb._params import Uncertainty
    from nanofb.validate import validate_design

    d = load_design("examples/weak-noise-quiet-design.toml")
    d = replace(d, uncertainty=Uncertainty(Dk_c=0.01))
    v = validate_design(d, n_paths=3, t_end=0.1, progress=False)
    assert not v.all_passed and len(v.runs) == 1
    assert "calibration_k_c" in {c.name for c in v.check.failed}
    assert "not simulated" in v.stopped and "--force" in v.stopped
    assert check_design(d)["calibration_k_c"].passed is False  # the same row as nanofb check
