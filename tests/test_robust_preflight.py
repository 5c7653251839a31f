"""The cost pre-flight and the guards that stop absurd runs and diverging paths early (issue 14, item 2)."""

import math
from dataclasses import replace

import numpy as np
import pytest

import nanofb._config as config
from nanofb import PRESETS
from nanofb._config import CostError
from nanofb.cli import main
from nanofb.sim import _preflight as preflight
from nanofb.sim import check_cost, simulate, simulation_cost
from nanofb.sim._kernel import WORK_LEVEL
from nanofb.validate import validate_design

FB = PRESETS["paper-feedback"]


def test_a_picosecond_sample_period_is_refused_before_allocating():
    """Ts = 1e-12 s asked the window filter for T/Ts = 1e11 samples per path (745 GiB and more)."""
    d = replace(FB, controller=replace(FB.controller, Ts=1e-12))
    cost = simulation_cost(d, controller="paper", t_end=20.0, n_paths=20)
    assert cost.bytes >= 8 * (FB.controller.T / 1e-12) * 20  # the filter window alone
    with pytest.raises(CostError, match=r"controller samples per path .* of memory .* base steps"):
        simulate(d, controller="paper", t_end=20.0, n_paths=20, progress=False)


def test_a_tiny_window_gives_a_cost_error_not_a_save_every_error():
    d = replace(FB, controller=replace(FB.controller, T=1e-300))
    with pytest.raises(CostError) as info:
        simulate(d, controller="ideal", t_end=1.0, n_paths=2, progress=False)
    assert "save_every" not in str(info.value) and "force=True" in str(info.value)


def test_a_tiny_lattice_is_refused_for_its_phase_precision():
    d = replace(FB, plant=replace(FB.plant, a=1e-300))
    with pytest.raises(CostError, match="lattice periods"):
        simulate(d, controller="ideal", t_end=0.01, n_paths=2, progress=False)


def test_the_base_step_count_is_what_the_kernel_takes():
    """Open loop with weak noise never refines: the estimate is the kernel's own step counter."""
    d = PRESETS["weak-noise"]
    cost = simulation_cost(d, controller="open-loop", t_end=0.5, n_paths=3)
    res = simulate(d, controller="open-loop", t_end=0.5, n_paths=3, progress=False)
    assert int(res.ds["splits"].sum()) == 0
    assert cost.base_steps == pytest.approx(float(res.ds["steps"].sum()), rel=1e-12)
    assert cost.samples_per_path == pytest.approx(0.5 / d.controller.sample_period)
    assert cost.lattice_periods == pytest.approx(d.motion.v_star * 0.5 / d.plant.a)


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 1009, 20000, 2**20, 3 * 7 * 11 * 13 * 1009, 999983, 10**9 + 7])
def test_the_default_output_stride_always_divides(n):
    k = preflight.default_stride(n)
    assert n % k == 0 and 1 <= k <= n
    if n > 1000 and n % round(n / 1000) == 0:
        assert k == round(n / 1000)  # the old rule, where it worked
    elif n > 1000:  # else the divisor nearest n/1000 in ratio: no other divisor is closer
        want = n / 1000
        assert all(abs(math.log(d / want)) >= abs(math.log(k / want)) - 1e-12
                   for d in range(1, int(math.isqrt(n)) + 1) if n % d == 0 for d in (d, n // d))


def test_default_runs_are_not_refused_and_the_limits_are_settings(monkeypatch):
    for preset in PRESETS.values():
        check_cost(simulation_cost(preset, controller="paper"), progress=False)  # 20 paths x 20 s
    monkeypatch.setitem(config.defaults, "max_run_seconds", 1e-3)
    with pytest.raises(CostError, match="about"):
        check_cost(simulation_cost(FB, controller="paper"))
    check_cost(simulation_cost(FB, controller="paper"), force=True)
    monkeypatch.setitem(config.defaults, "max_run_seconds", -1)
    with pytest.raises(config.DesignError, match="max_run_seconds"):
        config.cost_limits()


def test_validate_and_reproduce_sum_their_runs(monkeypatch, capsys, tmp_path):
    unc = PRESETS["paper-uncertain"]
    one = simulation_cost(unc, controller="paper", t_end=20.0, n_paths=20).seconds
    monkeypatch.setitem(config.defaults, "max_run_seconds", 2.5 * one)  # one run passes, nine do not
    with pytest.raises(CostError, match=r"validate paper-uncertain \(\d+ runs\)"):
        validate_design(unc, controller="paper", n_paths=20, t_end=20.0, max_corners=8, progress=False)
    assert main(["validate", "preset:paper-uncertain", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --force to run it anyway" in err[0] and "force=True" not in err[0]
    monkeypatch.setitem(config.defaults, "max_run_seconds", 1.0)
    assert main(["reproduce", "--no-progress", "--out", str(tmp_path / "report")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reproduce" in err[0] and "--force" in err[0]


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_the_run_guard_stops_a_run_slower_than_its_limit(monkeypatch):
    """A fake clock: 1000 samples at 0.5 s each would take 8 min; the limit is 60 s."""
    clock = _Clock()
    monkeypatch.setattr(preflight.time, "perf_counter", clock)
    monkeypatch.setitem(config.defaults, "max_run_seconds", 60.0)
    guard = preflight.RunGuard("simulate x (paper)", 1000, force=False, progress=False)
    clock.t = 1.0
    guard.tick(2)  # first look: only sets the rate baseline
    clock.t = 2.0
    with pytest.raises(CostError, match=r"the rest would take about 8.\d+ min > 60 s"):
        guard.tick(4)
    forced = preflight.RunGuard("x", 1000, force=True, progress=False)
    for k in range(1, 10):
        clock.t += 1.0
        forced.tick(2 * k)


def test_a_slow_start_alone_does_not_stop_a_run(monkeypatch):
    """The first sample took 33 s, the next ones take a millisecond: the recent rate decides."""
    clock = _Clock()
    monkeypatch.setattr(preflight.time, "perf_counter", clock)
    monkeypatch.setitem(config.defaults, "max_run_seconds", 60.0)
    guard = preflight.RunGuard("x", 20000, force=False, progress=False)
    clock.t = 33.0
    guard.tick(1)
    clock.t = 34.5
    guard.tick(1501)  # 18499 samples at 1 ms: 18 s to go


def test_a_diverging_path_is_stopped_promptly():
    """`ideal` on paper-uncertain with D_xi = 0: the issue's 46.6 s (129.9 s here before the fix)."""
    unc = PRESETS["paper-uncertain"]
    d = replace(unc, plant=replace(unc.plant, D_xi=0.0))
    res = simulate(d, controller="ideal", t_end=4.0, n_paths=2, progress=False)
    assert res.status_counts() == {"unresolved": 2}
    assert (res.ds["failure_time"].values < 0.37).all()  # where |x - v* t| reaches x_max: 0.370 s
    n_sub = round(res.ds.attrs["Ts"] / res.ds.attrs["dt"])
    # stopped in the interval where its unresolved steps reach the limit (few before it) ...
    assert (res.ds["unresolved"].values <= 2 * n_sub * 2**WORK_LEVEL).all()
    # ... after under 1 % of the 35 million steps per path it took to reach x_max before
    assert (res.ds["steps"].values < 350_000).all()


@pytest.mark.parametrize(("preset", "controller"), [("paper-feedback", "paper"), ("paper-uncertain", "paper"),
                                                    ("paper-open-loop-stickslip", "open-loop"),
                                                    ("weak-noise", "ideal"), ("weak-noise-fast", "analysis")])
def test_resolved_runs_never_meet_the_work_limit(preset, controller):
    res = simulate(PRESETS[preset], controller=controller, t_end=0.3, n_paths=3, progress=False)
    assert "unresolved" not in res.status_counts()
    # the limit is 2**WORK_LEVEL unresolved steps per base step; these runs take 0 to 0.03
    assert (res.ds["unresolved"].values * res.ds.attrs["dt"] / 0.3 < 0.1).all()


@pytest.mark.parametrize("change", [{"k_c": 1e300}, {"F_f1": 1e-300}, {"F_f2": 1e300}])
def test_designs_built_in_code_meet_the_same_ranges_in_region_and_validate(change):
    """The loader refuses these files; built in Python they used to raise LinAlgError in region."""
    from nanofb._params import DesignError
    from nanofb.analysis import stability_region

    d = replace(FB, plant=replace(FB.plant, **change))
    (key,) = change
    with pytest.raises(DesignError, match=rf"plant\.{key}: .* outside the plausible range"):
        stability_region(d, k_x=np.array([1.0, 10.0]), k_I=np.array([0.1, 1.0]), mc_samples=0)
    with pytest.raises(DesignError, match=rf"plant\.{key}"):
        validate_design(d, n_paths=3, t_end=0.1, progress=False)
