"""The simulate() API: result structure, reproducibility, failure flags, input errors, output."""

import json
from dataclasses import replace

import numba
import numpy as np
import pytest

from nanofb import PRESETS, DesignError
from nanofb.sim import SimPlot, SimResult, StepControl, _ensemble, simulate

WN = PRESETS["weak-noise"]
PN = PRESETS["paper-feedback"]


@pytest.fixture(scope="module")
def small():
    return simulate(WN, controller="paper", t_end=0.2, n_paths=3, seed=4, progress=False)


def test_dataset_structure(small):
    ds = small.ds
    units = (("x", "nm"), ("v", "nm/s"), ("v_avg", "nm/s"), ("u", "nm"), ("xhat", "nm"), ("F_p", "nN"))
    for name, unit in units:
        assert ds[name].dims == ("path", "time") and ds[name].attrs["units"] == unit
    assert ds.x_star.dims == ("time",)
    np.testing.assert_allclose(ds.x_star.values, WN.motion.v_star * ds.time.values)
    for name in ("status", "status_code", "failure_time", "steps", "splits", "unresolved", "loop_roots_max"):
        assert ds[name].dims == ("path",)
    assert ds.time.attrs["units"] == "s" and ds.time.values[0] == 0
    assert ds.time.values[-1] == pytest.approx(0.2)
    for key in ("controller", "model", "friction", "scheme", "dt", "Ts", "seed", "v_meaning", "step_tol_x"):
        assert key in ds.attrs
    assert small.success and small.status_counts() == {"ok": 3}
    np.testing.assert_allclose(small.mean("x").values, ds.x.values.mean(axis=0))
    np.testing.assert_allclose(small.var("x").values, ds.x.values.var(axis=0, ddof=1))
    np.testing.assert_allclose(ds.F_p, PN.plant.k_c * (ds.u - ds.x))


def test_stationary_and_summary(small):
    st = small.stationary()
    assert st["window_s"] == [pytest.approx(0.1), pytest.approx(0.2)]
    # one unit system (the simulator's nm, nm/s, s), each key naming its unit: no SI twin
    units = {k: k.rsplit("_", 1)[-1] for k in st if k not in ("n_paths", "n_times", "v_meaning")}
    assert set(units.values()) <= {"nm", "nm2", "s"}, units
    assert not any(k.endswith(("_m", "_m_per_s")) for k in st)
    t = small.ds.time.values
    sel = t >= 0.1 - 1e-12
    e = small.ds.x.values[:, sel] - small.ds.x_star.values[sel]  # independent numpy reference
    assert st["mean_error_nm"] == pytest.approx(e.mean(), rel=1e-12)
    assert st["sigma_x_nm"] == pytest.approx(np.sqrt(e.var(axis=0, ddof=1).mean()), rel=1e-12)
    assert st["sigma_x_nm"] ** 2 == pytest.approx(st["var_x_nm2"], rel=1e-12)
    s = small.summary()
    json.dumps(s)
    assert s["paths"] == 3 and s["status"] == {"ok": 3}
    assert s["stationary"] == {k: st[k] for k in s["stationary"]}
    with pytest.raises(ValueError):
        small.stationary((5.0, 6.0))


def test_same_seed_same_arrays_any_thread_count():
    kw = dict(controller="paper", t_end=0.02, n_paths=6, seed=9, progress=False)
    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = simulate(PN, **kw)
        numba.set_num_threads(n0)
        b = simulate(PN, **kw)
    finally:
        numba.set_num_threads(n0)
    for name in ("x", "v", "u", "xhat"):
        np.testing.assert_array_equal(a.ds[name].values, b.ds[name].values)
    np.testing.assert_array_equal(a.ds.steps.values, b.ds.steps.values)
    # a path does not depend on how many others are simulated (serial or parallel kernel)
    one = simulate(PN, **{**kw, "n_paths": 1})
    np.testing.assert_array_equal(one.ds.x.values[0], a.ds.x.values[0])
    c = simulate(PN, **{**kw, "seed": 10})
    assert not np.array_equal(c.ds.x.values, a.ds.x.values)
    assert not np.array_equal(a.ds.x.values[0], a.ds.x.values[1])


@pytest.mark.parametrize("controller", ["open-loop", "ideal", "paper"])
def test_first_path_selects_the_same_paths(controller):
    kw = dict(controller=controller, t_end=0.02, n_paths=5, seed=3, progress=False)
    full = simulate(WN, **kw)
    part = simulate(WN, **{**kw, "n_paths": 2, "first_path": 3})
    np.testing.assert_array_equal(part.ds.path.values, [3, 4])
    for name in ("x", "v", "u", "xhat"):
        np.testing.assert_array_equal(part.ds[name].values, full.ds[name].values[3:])
    np.testing.assert_array_equal(part.ds.steps.values, full.ds.steps.values[3:])


def test_parallel_and_serial_kernels_agree(monkeypatch):
    # the Python-controller path picks a serial or a parallel kernel by the work per call
    kw = dict(controller="open-loop", controller_impl="python", t_end=0.01, n_paths=4, seed=2, progress=False)
    monkeypatch.setattr(_ensemble, "_PARALLEL_MIN_STEPS", 10**12)
    a = simulate(PN, **kw)
    monkeypatch.setattr(_ensemble, "_PARALLEL_MIN_STEPS", 0)
    b = simulate(PN, **kw)
    np.testing.assert_array_equal(a.ds.x.values, b.ds.x.values)


def test_paper_law_paths_stop_and_flag_at_nonpositive_velocity():
    res = simulate(PN, controller="paper", friction="paper", t_end=0.01, n_paths=4, seed=1, progress=False)
    assert set(res.ds.status.values) == {"v<=0"}
    tf = res.ds.failure_time.values
    assert np.all((tf >= 0) & (tf < 0.01))
    t = res.ds.time.values
    for p in range(4):
        alive = t <= tf[p]
        assert np.all(np.isfinite(res.ds.x.values[p, alive]))
        assert np.all(np.isnan(res.ds.x.values[p, ~alive]))
        assert np.all(res.ds.v.values[p, alive] > 0)
    assert res.n_ok == 0 and not res.success


def test_no_nan_from_a_stable_run():
    res = simulate(PN, controller="paper", t_end=0.01, n_paths=3, seed=3, progress=False)
    assert res.success
    for name in ("x", "v", "v_avg", "u", "xhat", "F_p"):
        assert np.all(np.isfinite(res.ds[name].values))


def test_keyword_only_and_unknown_keywords():
    with pytest.raises(TypeError):
        simulate(WN, "paper")
    with pytest.raises(TypeError):
        simulate(WN, controler="paper")
    with pytest.raises(TypeError):
        simulate("weak-noise")


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(controller="nope"), "controller"),
        (dict(friction="dry"), "friction"),
        (dict(model="quantum"), "model"),
        (dict(scheme="rk4"), "scheme"),
        (dict(scheme="implicit", model="overdamped"), "scheme"),
        (dict(t_end=0.0105), "t_end"),
        (dict(dt=3e-4), "dt"),
        (dict(n_paths=0), "n_paths"),
        (dict(seed=-1), "seed"),
        (dict(dt=1e-4, brownian_dt=3e-4), "brownian_dt"),
        (dict(save_every=0.0015), "save_every"),
        (dict(Ts=-1.0), "Ts"),
        (dict(first_path=-1), "first_path"),
    ],
)
def test_bad_input_is_a_design_error(kw, key):
    args = dict(controller="ideal", t_end=0.01, n_paths=1, progress=False)
    args.update(kw)
    with pytest.raises(DesignError) as err:
        simulate(WN, **args)
    assert err.value.key.startswith(key)
    assert "\n" not in str(err.value)


def test_step_control_validates_itself():
    with pytest.raises(DesignError):
        StepControl(tol_x=0.0)
    with pytest.raises(DesignError):
        StepControl(max_level=-1)
    with pytest.raises(DesignError):
        StepControl(secant="yes")
    with pytest.raises(DesignError):
        StepControl(v_max=float("nan"))


def test_window_not_multiple_of_Ts_is_reported():
    d = WN.with_gains(T=0.1005)
    with pytest.raises(DesignError, match="controller.T"):
        simulate(d, controller="paper", t_end=0.01, n_paths=1, Ts=1e-3, progress=False)


def test_netcdf_roundtrip_and_plot(tmp_path, small):
    f = tmp_path / "run.nc"
    small.to_netcdf(f)
    back = SimResult.from_netcdf(f)
    np.testing.assert_array_equal(back.ds.x.values, small.ds.x.values)
    assert back.ds.x.attrs["units"] == "nm" and back.ds.attrs["controller"] == "paper"
    assert list(back.ds.status.values) == ["ok"] * 3
    h = small.plot()
    assert isinstance(h, SimPlot) and len(h.axes) == 3 and len(h.lines) > 0
    h2 = small.plot(si=True, n_show=0)
    assert "[m]" in h2.axes[0].get_ylabel()
    import matplotlib.pyplot as plt

    plt.close("all")


def test_uncertain_plant_is_integrated_exactly():
    # the plant uses the true (nominal + D) parameters; the controller keeps the nominal ones
    d = PRESETS["paper-uncertain"]
    d = replace(d, plant=replace(d.plant, D_xi=0.0, D_eta=0.0))
    res = simulate(d, controller="open-loop", t_end=0.01, n_paths=1, progress=False)
    kc_true = d.plant.k_c + d.uncertainty.Dk_c
    np.testing.assert_allclose(res.ds.F_p.values, kc_true * (res.ds.u - res.ds.x).values, rtol=1e-12)
