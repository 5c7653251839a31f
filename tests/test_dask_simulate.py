"""``simulate(scheduler=...)``: the paths as Dask tasks on a real LocalCluster of 2 worker processes.

The counter-based random numbers are keyed by the global path index, so the merged ensemble must
equal the one-process run bit for bit, whatever the chunk size.
"""

import json
import logging
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS, DesignError
from nanofb.cli import main
from nanofb.sim import SimResult, _ensemble, simulate
from nanofb.sim import dask_backend as sim_dask

WN = PRESETS["weak-noise"]
PN = PRESETS["paper-feedback"]


def _same(a: xr.Dataset, b: xr.Dataset) -> None:
    """Identical data, coordinates, dtypes and attributes, except the wall time and the history stamp."""
    a, b = a.copy(), b.copy()
    assert a.attrs.pop("wall_time_s") > 0 and b.attrs.pop("wall_time_s") > 0
    assert a.attrs.pop("history").endswith("simulate") and b.attrs.pop("history").endswith("simulate")
    # the cost estimate depends on how the work is spread (threads in one process, one per chunk)
    assert a.attrs.pop("dt_est_cost_s") > 0 and b.attrs.pop("dt_est_cost_s") > 0
    xr.testing.assert_identical(a, b)
    for name in a.variables:
        assert a[name].dtype == b[name].dtype, name
        np.testing.assert_array_equal(a[name].values, b[name].values)


@pytest.mark.parametrize("design,controller", [(WN, "open-loop"), (WN, "ideal"), (WN, "paper"),
                                               (PN, "paper")])
def test_bit_identical_to_the_plain_run_for_any_chunk_size(client, design, controller):
    kw = dict(controller=controller, t_end=0.02, n_paths=5, seed=4, progress=False)
    plain = simulate(design, **kw)
    for chunk in (1, 2, None):
        _same(plain.ds, simulate(design, **kw, scheduler=client, chunk_paths=chunk).ds)


def test_one_pilot_per_simulate_call_whatever_the_chunk_count():
    # threads (processes=False): the chunks run in this process, so the counter sees their pilots too
    import distributed

    kw = dict(controller="paper", t_end=0.02, n_paths=4, seed=4, progress=False)
    assert _ensemble.estimate(PN, _ensemble.SimSettings.resolve(PN, **{**kw, "n_paths": 1})).seconds > (
        _ensemble.RUN_SECONDS + _ensemble.PILOT_ABOVE_SECONDS)  # so that even a 1-path chunk is piloted

    def pilots(call) -> int:
        n0 = _ensemble.PILOT_RUNS
        call()
        return _ensemble.PILOT_RUNS - n0

    assert pilots(lambda: simulate(PN, **kw)) == 1
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
    with cluster, distributed.Client(cluster) as c:
        for chunk in (1, 3, None):  # 4, 2 and 2 chunks
            assert pilots(lambda: simulate(PN, **kw, scheduler=c, chunk_paths=chunk)) == 1  # noqa: B023
        # the counter does see a chunk's pilot: chunks that each make their own pre-flight (run=simulate,
        # as before) make one each
        assert pilots(lambda: sim_dask.simulate_distributed(PN, scheduler=c, run=simulate, chunk_paths=1,
                                                            **kw)) == 4


def test_first_path_keeps_global_indices(client):
    kw = dict(controller="paper", t_end=0.02, seed=1, progress=False)
    full = simulate(WN, **kw, n_paths=7)
    part = simulate(WN, **kw, n_paths=4, first_path=3, scheduler=client, chunk_paths=3)
    np.testing.assert_array_equal(part.ds.path.values, [3, 4, 5, 6])
    assert part.ds.attrs["first_path"] == 3 and part.ds.attrs["n_paths"] == 4
    _same(simulate(WN, **kw, n_paths=4, first_path=3).ds, part.ds)
    np.testing.assert_array_equal(part.ds.x.values, full.ds.x.values[3:])


def test_local_2_starts_a_cluster_prints_its_dashboard_and_matches(capsys):
    kw = dict(controller="paper", t_end=0.02, n_paths=4, seed=2, progress=False)
    res = simulate(PN, **kw, scheduler="local:2")
    err = capsys.readouterr().err
    assert "local cluster of 2 worker processes" in err and "dashboard http" in err
    _same(simulate(PN, **kw).ds, res.ds)


def test_a_design_error_of_a_chunk_is_raised_in_the_caller(client):
    with pytest.raises(DesignError, match="t_end"):
        simulate(WN, controller="paper", t_end=0.0015, n_paths=3, scheduler=client, progress=False)


@pytest.mark.parametrize("kw,key", [
    (dict(scheduler="bogus"), "scheduler"), (dict(scheduler="local:0"), "scheduler"),
    (dict(scheduler="local:two"), "scheduler"), (dict(scheduler=3), "scheduler"),
    (dict(chunk_paths=2), "chunk_paths"), (dict(scheduler="local", chunk_paths=0), "chunk_paths"),
])
def test_bad_scheduler_arguments(kw, key):
    with pytest.raises(DesignError) as exc:
        simulate(WN, t_end=0.01, n_paths=2, progress=False, **kw)
    assert exc.value.key == key


def test_an_unreachable_scheduler_is_a_design_error(monkeypatch):
    monkeypatch.setattr(sim_dask, "CONNECT_TIMEOUT_S", 0.5)
    with pytest.raises(DesignError, match="cannot connect to tcp://127.0.0.1:9"):
        simulate(WN, t_end=0.01, n_paths=2, progress=False, scheduler="tcp://127.0.0.1:9")


def test_cli_scheduler_matches_the_plain_cli_run(client, tmp_path, capsys):
    args = ["simulate", "preset:weak-noise", "--controller", "paper", "--paths", "5", "--t-end", "0.02",
            "--seed", "3", "--json"]
    assert main([*args, "-o", str(tmp_path / "plain.nc")]) == 0
    capsys.readouterr()
    assert main([*args, "-o", str(tmp_path / "dask.nc"), "--scheduler", client.scheduler.address,
                 "--chunk-paths", "2"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["paths"] == 5 and s["status"] == {"ok": 5}
    _same(SimResult.from_netcdf(tmp_path / "plain.nc").ds, SimResult.from_netcdf(tmp_path / "dask.nc").ds)


@pytest.mark.parametrize("args,option", [
    (["--scheduler", "bogus"], "--scheduler"), (["--scheduler", "local:0"], "--scheduler"),
    (["--chunk-paths", "2"], "--chunk-paths"), (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
])
def test_cli_bad_scheduler_one_line_exit_2(args, option, capsys, monkeypatch):
    monkeypatch.setattr(sim_dask, "CONNECT_TIMEOUT_S", 0.5)
    rc = main(["simulate", "preset:weak-noise", "--t-end", "0.01", "--paths", "2", "--json", *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith(f"nanofb simulate: error: {option}:") and "\n" not in err


def test_without_a_scheduler_the_dask_scheduler_is_not_imported():
    # dask's core is imported by pint (pint.compat) whenever it is installed; distributed and
    # nanofb's Dask module must not be
    code = ("import sys; from nanofb import PRESETS; from nanofb.sim import simulate; "
            "from nanofb.sweep import sweep; "
            "simulate(PRESETS['weak-noise'], t_end=0.01, n_paths=3, progress=False); "
            "sweep(PRESETS['weak-noise'], x='controller.k_x:1:2:2', n_paths=3, t_end=0.01, progress=False); "
            "print(sorted(m for m in sys.modules "
            "if m.startswith(('distributed', 'nanofb.sim.dask_backend'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         check=True)
    assert out.stdout.strip() == "[]"
