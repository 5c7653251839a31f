"""Settings (`nanofb._config`) and shared inputs (`nanofb._inputs`): one meaning everywhere."""

import numpy as np
import pytest

import nanofb._quantity
import nanofb.symbolic._cache
from nanofb import PRESETS, DesignError, dump_design
from nanofb._config import cache_enabled, progress_enabled, threads
from nanofb._inputs import (
    GAIN_AXES,
    REGION_AXIS_UNITS,
    SAMPLED_AXIS_UNITS,
    InputError,
    parse_axis,
    parse_bounds,
    parse_margin,
    parse_travel,
    resolve_design,
)
from nanofb.analysis import floquet
from nanofb.cli import flag_of, main
from nanofb.sim import simulate
from nanofb.tuning import SLIDERS, RegionGrid
from nanofb.validate import Runner, RunSettings

PROGRESS_ENV = ("NANOFB_NO_PROGRESS", "TQDM_DISABLE")


@pytest.fixture
def clean_env(monkeypatch):
    for name in (*PROGRESS_ENV, "NANOFB_NO_CACHE", "NANOFB_THREADS"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


@pytest.mark.parametrize(("value", "on"), [("1", False), ("yes", False), ("TRUE", False), (" on ", False),
                                           ("0", True), ("false", True), ("no", True), ("off", True),
                                           ("", True)])
def test_no_progress_flag_is_parsed_one_way(clean_env, value, on):
    clean_env.setenv("NANOFB_NO_PROGRESS", value)
    assert progress_enabled(None) is on
    assert progress_enabled(True) is on          # the environment wins over a default-on argument
    assert progress_enabled(False) is False      # an explicit "no" always wins
    assert Runner(RunSettings(progress=True)).progress is on


@pytest.mark.parametrize(("value", "on"), [("1", False), ("0", False), ("True", False), ("", True)])
def test_tqdm_disable_is_honoured_as_tqdm_reads_it(clean_env, value, on):
    """tqdm itself reads TQDM_DISABLE as bool(text): any non-empty value disables its bars."""
    clean_env.setenv("TQDM_DISABLE", value)
    assert progress_enabled(None) is on


@pytest.mark.parametrize(("value", "shown"), [("0", True), ("1", False)])
def test_sim_and_analysis_show_bars_by_the_same_rule(clean_env, capsys, value, shown):
    """NANOFB_NO_PROGRESS=0 used to turn bars on in analysis but off in sim."""
    clean_env.setenv("NANOFB_NO_PROGRESS", value)
    design = PRESETS["weak-noise"]
    simulate(design, controller="ideal", t_end=0.01, n_paths=2, progress=True)
    sim_err = capsys.readouterr().err
    from nanofb.analysis._floquet import floquet_spectral_radius

    floquet_spectral_radius(PRESETS["paper-uncertain"], n_sub=4, k_x=np.array([5.0, 6.0]), progress=None)
    fl_err = capsys.readouterr().err
    assert ("simulate ideal" in sim_err) is shown
    assert ("Floquet" in fl_err) is shown
    assert floquet(PRESETS["paper-uncertain"], n_sub=8).spectral_radius > 0  # no bar, no output


@pytest.mark.parametrize(("value", "on"),
                         [("1", False), ("yes", False), ("0", True), ("off", True), ("", True)])
def test_no_cache_flag_is_parsed_one_way(clean_env, value, on):
    clean_env.setenv("NANOFB_NO_CACHE", value)
    assert cache_enabled() is on
    # the symbolic cache reads the same function (pint's registry keeps no cache: issue 22)
    assert nanofb.symbolic._cache.cache_enabled is cache_enabled


def test_threads_setting(clean_env):
    assert threads() is None
    clean_env.setenv("NANOFB_THREADS", "1")
    assert threads() == 1
    run = dict(controller="ideal", t_end=0.02, n_paths=4, seed=3, progress=False)
    one = simulate(PRESETS["weak-noise"], **run)
    clean_env.delenv("NANOFB_THREADS")
    default = simulate(PRESETS["weak-noise"], **run)
    assert np.array_equal(one.ds["x"].values, default.ds["x"].values)  # results do not depend on threads
    for bad in ("0", "two", "-3"):
        clean_env.setenv("NANOFB_THREADS", bad)
        with pytest.raises(DesignError, match="NANOFB_THREADS"):
            threads()


def test_resolve_design_is_the_one_preset_lookup(tmp_path):
    assert resolve_design("preset:paper-feedback") is PRESETS["paper-feedback"]
    assert resolve_design(PRESETS["weak-noise"]) is PRESETS["weak-noise"]
    path = dump_design(PRESETS["paper-uncertain"], tmp_path / "u.toml")
    assert resolve_design(path) == resolve_design(str(path)) == PRESETS["paper-uncertain"]
    with pytest.raises(DesignError, match=r"^<preset>: unknown preset 'nope'; known: paper-open-loop-smooth"):
        resolve_design("preset:nope")
    with pytest.raises(DesignError, match="cannot read"):
        resolve_design(tmp_path / "missing.toml")


def test_axis_margin_travel_parsing():
    assert parse_axis("k_x:1:3000:240", "--x") == ("k_x", 1.0, 3000.0, 240)
    for text, problem in (("k_x:1:3000", "NAME:MIN:MAX:N"), ("kx:1:2:3", "unknown axis"),
                          ("k_x:2:1:3", "MIN < MAX"), ("T:0:1:3", "T must be > 0"), ("k_I:-1:1:3", ">= 0"),
                          ("k_x:0:1:1", "N must be"), ("k_x:a:1:3", "numbers")):
        with pytest.raises(InputError, match=problem) as info:
            parse_axis(text, "--x")
        assert info.value.option == "--x"
    assert parse_bounds("k_I:1e-3:1e10") == ("k_I", (1e-3, 1e10))
    with pytest.raises(InputError, match="^bounds: expected NAME:MIN:MAX"):
        parse_bounds("k_I:1")
    assert parse_margin(10) == 10.0
    for bad in (0.5, float("nan"), float("inf"), "10", True):
        with pytest.raises(InputError, match="^margin: must be a finite number >= 1"):
            parse_margin(bad)
    assert parse_travel("0.06 um") == pytest.approx(60.0)
    assert parse_travel(5) == 5.0 and parse_travel(None) is None
    for bad in ("3 s", "-1 nm", -1.0, float("inf")):
        with pytest.raises(InputError, match="^travel: "):
            parse_travel(bad)


def test_one_axis_parser_for_regions_sampled_regions_and_sweeps():
    """The region, sampled-region and sweep axes are one parser over the schema's keys."""
    from nanofb.sweep import SWEEP_KEYS
    from nanofb.sweep import parse_axis as sweep_axis

    region = parse_axis("k_x:1 N/m:3000:3", "--x")
    assert region == ("k_x", 1.0, 3000.0, 3) and region.key == "k_x"
    swept = sweep_axis("controller.k_x:1 N/m:3000:3")
    assert (swept.values[0], swept.values[-1], len(swept.values)) == (region.lo, region.hi, region.n)
    assert parse_axis("T:1 ms:0.1 s:2", "--y").lo == pytest.approx(1e-3, rel=1e-15)
    assert parse_axis("Ts:1 us:1 ms:2", "--y", keys=SAMPLED_AXIS_UNITS) == ("Ts", 1e-6, 1e-3, 2)
    root = parse_axis("plant.sqrt_D_xi:0.1:0.1:1", keys=SWEEP_KEYS, n_min=1)
    assert root == ("plant.sqrt_D_xi", 0.1, 0.1, 1)
    only_gains = "unknown axis 'Ts'; choose one of k_x, k_I, T, gamma_ft$"
    for text, keys, problem in (("Ts:1e-6:1e-3:3", None, only_gains),
                                ("Ts:0:1e-3:3", SAMPLED_AXIS_UNITS, "Ts must be > 0"),
                                ("plant.sqrt_D_xi:-1:1:3", SWEEP_KEYS, "plant.sqrt_D_xi must be >= 0"),
                                ("k_x:1 s:2:3", None, "wrong dimension"),
                                ("k_x:1:2:4001", None, "N must be between 2 and 4000")):
        with pytest.raises(InputError, match=problem):
            parse_axis(text, "--x", keys=keys)
    with pytest.raises(InputError, match="wrong dimension") as info:
        sweep_axis("controller.k_x:1 s:2:3", option="--y")
    assert info.value.option == "--y"
    assert set(SAMPLED_AXIS_UNITS) == set(REGION_AXIS_UNITS) | {"Ts"}


def test_the_cli_translates_keywords_to_its_flags(capsys, tmp_path):
    assert flag_of("n_paths") == "--paths" and flag_of("t_end") == "--t-end"
    assert flag_of("--x") == "--x" and flag_of("controller.k_x") == "controller.k_x"  # flags, design keys
    for argv, flag in ((["check", "preset:paper-feedback", "--margin", "0.5"], "--margin:"),
                       (["check", "preset:paper-feedback", "--travel", "3 s"], "--travel:"),
                       (["reproduce", "--quick", "--paths", "1", "--out", str(tmp_path), "--no-progress"],
                        "--paths:")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"error: {flag}" in err, err


def test_gain_axes_are_defined_once():
    """The tuner's sliders, the region panel's default ranges and the CLI axes all read GAIN_AXES."""
    assert list(SLIDERS) == list(GAIN_AXES)
    for name, axis in GAIN_AXES.items():
        s = SLIDERS[name]
        assert (s.unit, s.lo, s.hi, s.log) == (axis.unit, axis.lo, axis.hi, axis.log)
    grid = RegionGrid()
    assert grid.x_range == (GAIN_AXES["k_x"].lo, GAIN_AXES["k_x"].hi)
    assert grid.y_range == (GAIN_AXES["k_I"].lo, GAIN_AXES["k_I"].hi)
    assert not GAIN_AXES["T"].admits(0.0) and GAIN_AXES["k_x"].admits(0.0)
