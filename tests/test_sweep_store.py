"""The sweep cell store verifies what it reads (issue 22): edited, NaN, deleted or mistyped cells.

Every planted cell must be recomputed with a warning naming its file, the result must equal the
uninterrupted sweep, and the command line must exit 0 (never 3) with the warning on one line.
"""

import json
import math

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS
from nanofb.cli import main
from nanofb.sweep import CellStore, SweepAxis, sweep
from nanofb.sweep._cells import record_checksum, verify_record
from nanofb.sweep._store import CellStoreWarning

PN = PRESETS["paper-feedback"]
#: 2 cells of 4-path, 0.02 s ensembles (one that reaches t_end, one the ideal loop loses)
KW = dict(x=SweepAxis("controller.k_x", (0.5, 1.0)), controller="paper", n_paths=4, t_end=0.02, seed=3,
          progress=False)


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A finished sweep with its store: (result, store folder, cell files)."""
    root = tmp_path_factory.mktemp("store") / "cells"
    res = sweep(PN, **KW, store=root)
    files = sorted(root.glob("*/cell-*.json"))
    assert len(files) == 2
    return res, root, files


def _edit(path, change):
    rec = json.loads(path.read_text())
    change(rec)
    path.write_text(json.dumps(rec))


EDITS = {
    "sigma_x 999": lambda r: r.update(sigma_x=999.0),
    "mean_error 0": lambda r: r.update(mean_error=0.0),
    "other status counts (checksum recomputed)": lambda r: (r.update(status={"ok": 40}),
                                                            r.update(checksum=record_checksum(r))),
    "a deleted key (checksum recomputed)": lambda r: (r.pop("sigma_x_se"),
                                                      r.update(checksum=record_checksum(r))),
    "a wrong type (checksum recomputed)": lambda r: (r.update(sigma_x="0.1"),
                                                     r.update(checksum=record_checksum(r))),
    "negative sigma_x (checksum recomputed)": lambda r: (r.update(sigma_x=-1.0),
                                                         r.update(checksum=record_checksum(r))),
    "no checksum (an older store)": lambda r: r.pop("checksum"),
}


@pytest.mark.parametrize("kind", list(EDITS))
def test_edited_cell_is_recomputed_with_a_warning(stored, kind):
    res, root, files = stored
    original = files[0].read_bytes()
    try:
        _edit(files[0], EDITS[kind])
        with pytest.warns(CellStoreWarning, match=files[0].name):
            again = sweep(PN, **KW, store=root)
        assert again.cells_run == 1 and again.cells_reused == 1
        xr.testing.assert_identical(again.ds.drop_vars("wall_time"), res.ds.drop_vars("wall_time"))
        fp = json.loads(original)["fingerprint"]
        assert verify_record(json.loads(files[0].read_text()), 0, fp, 4) == ""  # rewritten sound
    finally:
        files[0].write_bytes(original)


def test_nan_token_never_reaches_the_result(stored):
    res, root, files = stored
    original = files[0].read_bytes()
    try:
        files[0].write_text(original.decode().replace(f'"sigma_x": {json.loads(original)["sigma_x"]!r}',
                                                      '"sigma_x": NaN'))
        assert "NaN" in files[0].read_text()
        with pytest.warns(CellStoreWarning, match="NaN"):
            again = sweep(PN, **KW, store=root)
        assert math.isfinite(float(again.ds.sigma_x.values[0]))
        np.testing.assert_array_equal(again.ds.sigma_x.values, res.ds.sigma_x.values)
    finally:
        files[0].write_bytes(original)


def test_unedited_store_is_reused_silently(stored, recwarn):
    res, root, _ = stored
    again = sweep(PN, **KW, store=root)
    assert again.cells_run == 0 and again.cells_reused == 2 and not recwarn.list


def test_verify_record_reasons():
    fp = "f" * 64
    rec = {"index": 0, "fingerprint": fp, "failure": "", "status": {"ok": 4}, "stick_slip": 0,
           "mean_error": 0.1, "mean_error_se": 0.01, "sigma_x": 0.2, "sigma_x_se": 0.02,
           "stick_slip_index": 1.0, "stick_slip_noise_floor": 0.1, "wall_time": 0.5}
    rec["checksum"] = record_checksum(rec)
    assert verify_record(rec, 0, fp, 4) == ""
    assert "other settings" in verify_record(rec, 0, "0" * 64, 4)
    assert "cell 0, not 1" in verify_record(rec, 1, fp, 4)
    assert "sum to 4, not the sweep's 6" in verify_record(rec, 0, fp, 6)
    bad = {**rec, "stick_slip": 7}
    bad["checksum"] = record_checksum(bad)
    assert "stick_slip" in verify_record(bad, 0, fp, 4)
    failed = {**rec, "failure": "diverged"}
    failed["checksum"] = record_checksum(failed)
    assert "failed cell holds metrics" in verify_record(failed, 0, fp, 4)
    assert verify_record([1], 0, fp, 4) == "not a JSON object"


def test_cli_edited_cell_exit_0_and_one_warning_line(tmp_path, capsys):
    out = tmp_path / "s.nc"
    args = ["sweep", "preset:paper-feedback", "--x", "controller.k_x:0.5:1:2", "--paths", "4", "--t-end",
            "0.02", "--seed", "3", "--no-progress", "-o", str(out)]
    assert main(args) == 0
    cell = sorted((tmp_path / "s.nc.cells").glob("*/cell-000001.json"))[0]
    _edit(cell, lambda r: r.pop("status"))
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "cell-000001.json" in ln]
    assert len(lines) == 1 and lines[0].startswith("nanofb sweep: warning: sweep cell store:"), err
    assert "missing status" in lines[0] and "recomputing cell 1" in lines[0]


def test_store_put_writes_a_checksum(tmp_path):
    store = CellStore(tmp_path, "a" * 64, {"n_paths": 4})
    rec = {"index": 2, "fingerprint": "a" * 64, "failure": "bad design", "status": {}, "stick_slip": -2,
           "mean_error": None, "mean_error_se": None, "sigma_x": None, "sigma_x_se": None,
           "stick_slip_index": None, "stick_slip_noise_floor": None, "wall_time": 0.0}
    store.put(rec)
    written = json.loads(store.path(2).read_text())
    assert written["checksum"] == record_checksum(rec)
    assert store.load(3) == {2: rec}
