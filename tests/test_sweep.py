"""``nanofb sweep`` / ``nanofb.sweep.sweep``: grid cells, metrics, netCDF, map, resume, bad input.

Dask runs use a real LocalCluster of 2 worker processes; resume is tested by killing a real sweep
process (SIGINT and SIGKILL) and rerunning the same command.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS, DesignError, Uncertainty
from nanofb.cli import main
from nanofb.sim import CONTROLLERS, REASONS, simulate
from nanofb.sim import dask_backend as sim_dask
from nanofb.sweep import SweepAxis, SweepResult, parse_axis, sweep, with_value
from nanofb.validate import stick_slip

PN = PRESETS["paper-feedback"]
WN = PRESETS["weak-noise"]
#: 3 x 3 cells of 6-path, 0.05 s ensembles of the paper's feedback experiment.
GRID = dict(x=SweepAxis.range("controller.k_x", 0.5, 8.0, 3, log=True),
            y=SweepAxis.range("controller.k_I", 1e-2, 1e11, 3, log=True),
            controller="paper", n_paths=6, t_end=0.05, seed=5)
CLI = ["sweep", "preset:paper-feedback", "--x", "controller.k_x:0.5:8:3", "--y", "controller.k_I:1e-2:1e11:3",
       "--log", "--controller", "paper", "--paths", "6", "--t-end", "0.05", "--seed", "5", "--no-progress"]


@pytest.fixture(scope="module")
def reference(client):
    """The uninterrupted sweep of GRID, run on the cluster."""
    return sweep(PN, **GRID, scheduler=client, progress=False)


def _same_cells(a: xr.Dataset, b: xr.Dataset) -> None:
    """Every variable but the wall time identical; same coordinates."""
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        if name != "wall_time":
            xr.testing.assert_identical(a[name], b[name])


# ---------------------------------------------------------------- axes
def test_parse_axis_units_log_and_sqrt_keys():
    ax = parse_axis("controller.Ts:0.1 ms:1 ms:2", option="--x")
    assert ax.key == "controller.Ts" and ax.unit == "s"
    assert ax.values == pytest.approx((1e-4, 1e-3), rel=1e-15)
    lg = parse_axis("controller.k_x:1:100:3", log=True, option="--y")
    assert lg.values == pytest.approx((1.0, 10.0, 100.0), rel=1e-14) and lg.log
    assert parse_axis("plant.F_f2:15 nN:15 nN:1").values == (15.0,)
    d = with_value(PN, "plant.sqrt_D_xi", 0.3)
    assert d.plant.D_xi == pytest.approx(0.09, rel=1e-15)
    u = with_value(PN, "uncertainty.Da", 0.01)
    assert u.uncertainty == Uncertainty(Da=0.01) and PN.uncertainty is None
    ts = with_value(PN.with_gains(Ts=1e-3), "controller.T", 0.2)  # T/Ts kept when Ts is explicit
    assert ts.controller.T == 0.2 and ts.controller.Ts == pytest.approx(2e-3, rel=1e-12)
    with pytest.raises(DesignError, match="controller.k_x: must be >= 0"):
        with_value(PN, "controller.k_x", -1.0)


@pytest.mark.parametrize("text,log,problem", [
    ("controller.kx:1:2:3", False, "unknown axis 'controller.kx'; choose one of controller.k_x, "),
    ("controller.estimator:1:2:3", False, "unknown axis"),
    ("controller.k_x:1 s:2 s:3", False, "wrong dimension"),
    ("controller.k_x:2:1:3", False, "empty range"),
    ("controller.k_x:1:1:3", False, "empty range"),
    ("controller.k_x:1:2:0", False, "N must be an integer >= 1"),
    ("controller.k_x:0:2:3", True, "log spacing needs MIN > 0"),
    ("controller.k_x:1:2", False, "expected KEY:MIN:MAX:N"),
    ("controller.k_x:1:2:x", False, "N must be an integer"),
])
def test_parse_axis_rejects(text, log, problem):
    with pytest.raises(DesignError, match=problem) as exc:
        parse_axis(text, log=log, option="--x")
    assert exc.value.key == "--x"


# ---------------------------------------------------------------- cells
def test_cells_are_the_ensembles_of_their_designs_and_dask_equals_serial(client, reference):
    ds = reference.ds
    assert ds["sigma_x"].dims == ("controller.k_I", "controller.k_x")
    # cell (k_x[2], k_I[1]) recomputed from its own design, independently of the sweep machinery
    kx, kI = ds["controller.k_x"].values[2], ds["controller.k_I"].values[1]
    d = PN.with_gains(k_x=kx, k_I=kI)
    res = simulate(d, controller="paper", n_paths=6, t_end=0.05, seed=5, progress=False)
    st, ss = res.stationary(), stick_slip(res, d)
    cell = ds.isel({"controller.k_x": 2, "controller.k_I": 1})
    assert float(cell.sigma_x) == st["sigma_x_nm"] and float(cell.sigma_x_se) == st["sigma_x_se_nm"]
    assert float(cell.mean_error) == st["mean_error_nm"]
    assert float(cell.mean_error_se) == st["mean_error_se_nm"]
    assert float(cell.stick_slip_index) == ss.index
    assert int(cell.paths.sel(status="ok")) == res.n_ok == 6 and str(cell.failure.values) == ""
    # the same sweep in this process, one cell after another, gives the same cells
    _same_cells(ds, sweep(PN, **GRID, progress=False).ds)


def test_design_failures_are_recorded_not_retried(tmp_path):
    # k_x = -1 is an invalid design; the ideal estimator with k_x = 5 k_c diverges on every path
    kw = dict(x=SweepAxis("controller.k_x", (-1.0, 0.5, 5.0)), controller="ideal", n_paths=4, t_end=0.05,
              seed=0, store=tmp_path / "cells", progress=False)
    r = sweep(PN, **kw)
    fail = r.ds["failure"].values
    assert fail[0] == "controller.k_x: must be >= 0, got -1 N/m" and fail[1] == ""
    assert fail[2].startswith("0 of 4 paths reached t_end (diverged 4)")
    assert int(r.ds.paths.sel(status="diverged")[2]) == 4 and np.isnan(r.ds.sigma_x.values[2])
    assert r.n_failed == 2 and r.cells_run == 2
    again = sweep(PN, **kw)  # failed cells are finished cells: nothing runs again
    assert again.cells_run == 0 and again.cells_reused == 3
    xr.testing.assert_identical(again.ds, r.ds)


def test_a_worker_that_dies_mid_task_is_rerun(client, reference, tmp_path):
    marker = str(tmp_path / "died-once")
    paper = CONTROLLERS["paper"]

    def dies_once(design, *, Ts, n_paths):  # pickled by value to the workers
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)  # the worker process dies in the middle of its task
        return paper.python(design, Ts=Ts, n_paths=n_paths)

    y0 = SweepAxis("controller.k_I", GRID["y"].values[:1], log=True)  # the first row of GRID
    r = sweep(PN, **{**GRID, "controller": dies_once, "y": y0}, scheduler=client, progress=False,
              store=tmp_path / "cells")
    assert os.path.exists(marker) and r.cells_run == 3
    _same_cells(reference.ds.isel({"controller.k_I": [0]}), r.ds)


# ---------------------------------------------------------------- output
def test_netcdf_dims_units_attrs_round_trip(reference, tmp_path):
    path = reference.to_netcdf(tmp_path / "sweep.nc")
    back = SweepResult.from_netcdf(path)
    xr.testing.assert_identical(back.ds, reference.ds)
    ds = back.ds
    assert dict(ds.sizes) == {"controller.k_I": 3, "controller.k_x": 3, "status": len(REASONS)}
    assert ds["controller.k_x"].attrs["units"] == "N/m" and ds["controller.k_x"].attrs["spacing"] == "log"
    for name, unit in (("mean_error", "nm"), ("mean_error_se", "nm"), ("sigma_x", "nm"),
                       ("sigma_x_se", "nm"), ("stick_slip_index", "1"), ("wall_time", "s")):
        assert ds[name].attrs["units"] == unit
    assert ds["paths"].dims == ("status", "controller.k_I", "controller.k_x")
    np.testing.assert_array_equal(ds.paths.sum("status").values, 6)
    assert ds.attrs["nanofb_version"] == __import__("nanofb").__version__
    assert back.design == PN and len(ds.attrs["fingerprint"]) == 64
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_plot_handles(reference):
    import matplotlib.pyplot as plt

    h = reference.plot("sigma_x")
    assert h.boundary and "stability_region" in h.boundary_note and h.colorbar is not None
    x, y = h.boundary[0].get_data()  # the Routh-Hurwitz line k_I = F_f1 (k_c + k_x) / (m v*)
    p = PN.plant
    np.testing.assert_allclose(y, p.F_f1 * (p.k_c + np.asarray(x)) / (p.m * PN.motion.v_star), rtol=1e-9)
    plt.close(h.figure)
    one = sweep(WN, x="plant.F_f2:0:0.5:2", controller="open-loop", n_paths=3, t_end=0.05, progress=False)
    h1 = one.plot("sigma_x")
    assert h1.boundary == [] and "one swept key" in h1.boundary_note
    two = sweep(WN, x="plant.F_f2:0:0.5:2", y="controller.k_x:1:2:2", controller="open-loop", n_paths=3,
                t_end=0.05, progress=False)
    h2 = two.plot("mean_error")
    assert h2.boundary == [] and h2.boundary_note.startswith("no linear stability boundary for plant.F_f2")
    with pytest.raises(ValueError, match="metric"):
        two.plot("nope")
    plt.close("all")


def test_progress_bar_over_cells(capsys, monkeypatch):
    monkeypatch.delenv("NANOFB_NO_PROGRESS", raising=False)
    sweep(WN, x="controller.k_x:1:2:2", controller="open-loop", n_paths=3, t_end=0.01)
    err = capsys.readouterr().err
    assert "sweep open-loop" in err and "/2 [" in err  # one bar over the 2 cells
    sweep(WN, x="controller.k_x:1:2:2", controller="open-loop", n_paths=3, t_end=0.01, progress=False)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------- resume
def _kill_after(args: list[str], store: str, n_stored: int, sig: int) -> int:
    """Start ``nanofb sweep`` in a subprocess, send ``sig`` once ``n_stored`` cells are stored."""
    proc = subprocess.Popen([sys.executable, "-m", "nanofb", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            cells = [f for d in _dirs(store) for f in os.listdir(d) if f.startswith("cell-")]
            if len(cells) >= n_stored:
                proc.send_signal(sig)
                break
            time.sleep(0.01)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode


def _dirs(store: str) -> list[str]:
    return [os.path.join(store, d) for d in os.listdir(store)] if os.path.isdir(store) else []


def _stored(store: str) -> dict[str, int]:
    return {f: os.stat(os.path.join(d, f)).st_mtime_ns for d in _dirs(store) for f in os.listdir(d)
            if f.startswith("cell-")}


@pytest.mark.parametrize("sig,use_cluster", [(signal.SIGINT, True), (signal.SIGKILL, False)])
def test_resume_after_an_interrupt_runs_only_the_missing_cells(sig, use_cluster, client, reference, tmp_path,
                                                               capsys):
    out = str(tmp_path / "sweep.nc")
    args = [*CLI, "-o", out] + (["--scheduler", client.scheduler.address] if use_cluster else [])
    rc = _kill_after(args, out + ".cells", 2, sig)
    assert rc == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    before = _stored(out + ".cells")
    assert 2 <= len(before) < 9 and not os.path.exists(out)
    assert main([*args, "--json"]) == 0  # the same command again
    s = json.loads(capsys.readouterr().out)
    assert s["cells_reused"] == len(before) and s["cells_run"] == 9 - len(before)
    after = _stored(out + ".cells")
    assert len(after) == 9 and all(after[f] == t for f, t in before.items())  # none rewritten
    _same_cells(reference.ds, SweepResult.from_netcdf(out).ds)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("args,option", [
    (["--x", "controller.kx:1:2:2"], "--x"),
    (["--x", "controller.k_x:1 s:2 s:2"], "--x"),
    (["--x", "controller.k_x:2:1:2"], "--x"),
    (["--x", "controller.k_x:1:2:0"], "--x"),
    (["--x", "controller.k_x:0:2:2", "--xlog"], "--x"),
    (["--x", "controller.k_x:1:2:2", "--y", "controller.k_I:-1:2:2", "--log"], "--y"),
    (["--x", "controller.k_x:1:2:2", "--y", "controller.k_x:1:2:2"], "--y"),
    (["--x", "plant.D_xi:1:2:2", "--y", "plant.sqrt_D_xi:1:2:2"], "--y"),
    (["--x", "controller.k_x:1:2:2", "--ylog"], "--ylog"),
    (["--x", "controller.k_x:1:2:2", "--paths", "1"], "--paths"),
    (["--x", "controller.k_x:1:2:2", "--controller", "pid"], "--controller"),
    (["--x", "controller.k_x:1:2:2", "--window", "0.5", "2"], "--window"),
    (["--x", "controller.k_x:1:2:2", "--scheduler", "nowhere"], "--scheduler"),
    (["--x", "controller.k_x:1:2:2", "--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
])
def test_bad_input_one_line_exit_2_before_any_work(args, option, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sim_dask, "CONNECT_TIMEOUT_S", 0.5)
    out = tmp_path / "s.nc"
    rc = main(["sweep", "preset:weak-noise", "--t-end", "1", "-o", str(out), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith(f"nanofb sweep: error: {option}:") and "\n" not in err, err
    assert os.listdir(tmp_path) == []  # nothing written, no store created
