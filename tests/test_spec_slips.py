"""Per-path stick-slip and the slip measures (docs/design.md) against closed forms."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS
from nanofb.sim import SimResult
from nanofb.validate import stick_slip
from nanofb.validate._metrics import FULL_SITE_INDEX, path_slips, path_slips_of

A, V = 0.25, 3.0  # lattice constant [nm], v* [nm/s]
W = A / (4 * V)  # the stick-slip window
DT = W / 8  # output interval, as a validation's
PERIOD = 32  # outputs per lattice site: a site takes a/v* = 4 W = 32 DT


def _staircase(n_paths: int, n_sites: int, f_lo: float, f_hi: float) -> tuple[np.ndarray, ...]:
    """Paths that stick for a site's time and slip one site between two outputs, at staggered phases.

    In each period of 32 outputs the force rises linearly from ``f_lo`` (just after a slip) to
    ``f_hi`` (just before the next) while x stands still; the slip takes x one site forward.
    """
    k = np.arange(n_sites * PERIOD + 1)
    t = k * DT
    xs, fs = [], []
    for p in range(n_paths):
        j = k + p * PERIOD // n_paths  # path p is p/n of a site ahead in its cycle
        xs.append(A * (j // PERIOD))
        fs.append(f_lo + (f_hi - f_lo) * (j % PERIOD) / (PERIOD - 1))
    return t, np.array(xs, dtype=float), np.array(fs)


def _result(t: np.ndarray, xs: np.ndarray, fs: np.ndarray) -> SimResult:
    n = xs.shape[0]
    ds = xr.Dataset({"x": (("path", "time"), xs), "F_p": (("path", "time"), fs),
                     "status_code": ("path", np.zeros(n, dtype=int))}, coords={"time": t})
    return SimResult(ds)


def test_per_path_criterion_catches_slips_the_ensemble_mean_hides():
    design = PRESETS["weak-noise-quiet"]  # a = 0.25 nm, v* = 3 nm/s, no uncertainty
    assert (design.plant.a, design.motion.v_star) == (A, V)
    t, xs, fs = _staircase(8, 24, 5.0, 15.0)
    res = _result(t, xs, fs)
    window = (t[-1] / 2, t[-1])
    mean = stick_slip(res, design, window=window)
    # eight phases an eighth of a site apart: the mean advances a/8 every W/2, its windowed velocity
    # stays within [v*/2, 3 v*/2] and the mean criterion sees smooth sliding
    assert mean.present is False and mean.index <= 1.5 + 1e-9
    ps = path_slips_of(res, design, window=window)
    # each path covers a whole site within one window: v_w = a/W = 4 v* exactly, and no jitter
    assert ps.noise_floor == 0.0 and ps.present is True
    assert ps.index == pytest.approx((FULL_SITE_INDEX,) * 8, rel=1e-12)
    # the slip beyond the reference: a jump of a over one output interval, minus v* DT
    assert ps.slip_nm == pytest.approx((A - V * DT,) * 8, rel=1e-12)
    # every slip drops the force linearly in x from f_hi to f_lo: (f_hi + f_lo)/2 per site times a
    assert ps.dissipation_per_site == pytest.approx((A * (15.0 + 5.0) / 2,) * 8, rel=1e-12)


def test_jumps_on_a_smooth_ramp_and_constant_force_give_the_jump_and_F_a():
    rng = np.random.default_rng(7)
    t = np.arange(0, 800) * DT
    jumps = [0.05, 0.2, 0.13]
    xs = np.tile(V * t, (3, 1))
    for p, size in enumerate(jumps):
        k = int(rng.integers(450, 780))
        xs[p, k:] += size  # a jump between outputs k-1 and k
    fs = np.full_like(xs, 11.0)
    ps = path_slips(t, xs, fs, a=A, v_star=V, friction_at_v_star=11.0, window=(t[-1] / 2, t[-1]))
    assert ps.slip_nm == pytest.approx(jumps, abs=1e-12)
    # a constant force does F dx of work: F a per site whatever the jumps
    assert ps.dissipation_per_site == pytest.approx((11.0 * A,) * 3, rel=1e-12)
    assert ps.dissipation_smooth == pytest.approx(11.0 * A)
    # a jump within one window raises that path's windowed velocity by size/W
    assert ps.index == pytest.approx([1 + s / (W * V) for s in jumps], rel=1e-9)


def test_gaussian_jitter_alone_is_not_a_slip_and_its_floor_is_its_sigma():
    rng = np.random.default_rng(3)
    n, sig = 16, 0.4  # windowed velocity jitter of 0.4 v* per path (the paper's noise: about 0.3)
    t = np.arange(0, 4000) * DT
    # position noise whose W-increments have sigma_v * W: independent values spaced a window apart,
    # linearly interpolated, give increments over W with standard deviation sqrt(2) s
    knots = np.arange(0, t[-1] + W, W)
    s = sig * V * W / math.sqrt(2)
    xs = np.array([V * t + np.interp(t, knots, rng.normal(0, s, knots.size)) for _ in range(n)])
    ps = path_slips(t, xs, np.ones_like(xs), a=A, v_star=V, friction_at_v_star=1.0,
                    window=(t[-1] / 2, t[-1]))
    n_windows = n * (t[-1] / 2) / W
    assert ps.z == pytest.approx(math.sqrt(2 * math.log(n_windows)))
    # the robust floor is within 20 % of the jitter (v_w between knots mixes two increments: smaller)
    assert 0.6 * sig < ps.noise_floor < 1.1 * sig
    assert ps.max_index > 2.0  # the jitter reaches the threshold 2 on some path ...
    assert ps.present is False  # ... but not the threshold net of the noise, 2 + z f
    # a slip over one site on one path shows above that level
    xs[5, 3000:] += A
    ps = path_slips(t, xs, np.ones_like(xs), a=A, v_star=V, friction_at_v_star=1.0,
                    window=(t[-1] / 2, t[-1]))
    assert ps.present is True and int(np.argmax(ps.index)) == 5


def test_noise_that_hides_a_whole_site_slip_cannot_decide():
    rng = np.random.default_rng(4)
    t = np.arange(0, 800) * DT
    xs = V * t + rng.normal(0, 2 * A, (6, t.size))  # jitter of several sites per window
    ps = path_slips(t, xs, np.ones_like(xs), a=A, v_star=V, friction_at_v_star=1.0,
                    window=(t[-1] / 2, t[-1]))
    assert ps.z * ps.noise_floor >= FULL_SITE_INDEX - 1 and ps.present is None


def test_open_loop_smooth_sliding_dissipates_F_f_of_v_star_per_site():
    """Without lattice force or noise the tip slides at v* under a constant force F_f(v*)."""
    from nanofb.sim import simulate

    base = PRESETS["weak-noise-quiet"]
    plant = replace(base.plant, F_f2=0.0, D_xi=0.0, D_eta=0.0)
    ff = plant.F_f0 + plant.F_f1 * math.log(V / plant.v_1)
    # start in steady sliding: the spring already stretched by F_f(v*)/k_c
    d = replace(base, plant=plant, controller=replace(base.controller, Ts=1e-5),
                initial=replace(base.initial, x0=-ff / plant.k_c))
    res = simulate(d, controller="open-loop", t_end=1.0, n_paths=2, save_every=2.5e-4, progress=False)
    ps = path_slips_of(res, d)
    assert ps.dissipation_smooth == pytest.approx(ff * A, rel=1e-12)
    assert ps.dissipation_per_site == pytest.approx((ff * A,) * 2, rel=1e-6)
    assert max(abs(s) for s in ps.slip_nm) < 1e-6 and ps.present is False
    assert ps.index == pytest.approx((1.0, 1.0), abs=1e-6)


def test_open_loop_stick_slip_shows_on_every_path_and_dissipates_more_than_smooth_sliding():
    """A lattice far stiffer than the spring, 2 pi F_f2/a = 200 k_c, sticks and slips in open loop."""
    from nanofb.sim import simulate

    base = PRESETS["weak-noise-quiet"]
    p = replace(base.plant, F_f2=8.0, D_xi=0.0, D_eta=0.0)
    x0 = -(p.F_f0 + p.F_f1 * math.log(V / p.v_1)) / p.k_c  # the spring stretched to sliding friction
    d = replace(base, plant=p, controller=replace(base.controller, Ts=1e-5),
                initial=replace(base.initial, x0=x0))
    res = simulate(d, controller="open-loop", t_end=2.5, n_paths=2, save_every=2.5e-4, progress=False)
    ps = path_slips_of(res, d)
    # a windowed velocity above 3 v*: over half a site beyond v* W within one quarter-site window
    assert ps.present is True and min(ps.index) > 3.0
    assert min(ps.slip_nm) > A / 2  # at least a half-site jump within two output intervals
    # the mean friction v ln v is convex: a mean velocity v* dissipates at least F_f(v*) a per site
    # in the friction (the lattice force does no net work over whole sites); the slips dissipate more
    assert min(ps.dissipation_per_site) > ps.dissipation_smooth


def test_the_lattice_potential_is_taken_out_of_a_window_of_partial_sites():
    """Sliding at v* against F_f + F_f2 sin(2 pi x/a + phi): F_f a per site over 2.4 sites too."""
    t = np.arange(0, 307) * DT  # about 9.6 sites of travel (32 outputs a site)
    x0 = np.array([[0.0], [0.07]])
    xs = x0 + V * t
    f_f, f_2, phi = 11.0, 15.0, 0.4
    fs = f_f + f_2 * np.sin(2 * np.pi * xs / A + phi)
    window = (t[-1] * 3 / 4, t[-1])  # the last 2.4 sites
    ps = path_slips(t, xs, fs, a=A, v_star=V, friction_at_v_star=f_f, window=window,
                    lattice_force=f_2, phase=phi)
    # the trapezoid integrates the sine to O((2 pi DT v*/a)^2 / 12) of its amplitude
    assert ps.dissipation_per_site == pytest.approx((f_f * A,) * 2, rel=1e-3)
    raw = path_slips(t, xs, fs, a=A, v_star=V, friction_at_v_star=f_f, window=window)
    assert max(abs(e - f_f * A) for e in raw.dissipation_per_site) > 0.01  # without: 7x the tolerance
