"""``nanofb simulate``: JSON summary, netCDF output, one-line errors with exit code 2."""

import json

import pytest

from nanofb.cli import main
from nanofb.sim import SimResult


def test_simulate_json_and_netcdf(tmp_path, capsys):
    out = tmp_path / "run.nc"
    rc = main(["simulate", "preset:weak-noise", "--controller", "paper", "--paths", "3", "--t-end", "0.2",
               "--seed", "2", "-o", str(out), "--json"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["paths"] == 3 and s["status"] == {"ok": 3}
    st = s["stationary"]
    assert st["window_s"] == [pytest.approx(0.1), pytest.approx(0.2)]
    for key in ("mean_error_nm", "sigma_x_nm", "mean_error_se_nm", "sigma_x_se_nm"):
        assert isinstance(st[key], float)
    assert s["wall_time_s"] > 0 and s["loop_roots_max"] > 1
    res = SimResult.from_netcdf(out)
    assert res.ds.sizes["path"] == 3 and res.ds.attrs["seed"] == 2


def test_simulate_text_output(capsys):
    rc = main(["simulate", "preset:weak-noise", "--controller", "ideal", "--paths", "3", "--t-end", "0.05",
               "--no-progress", "--window", "0.01", "0.05", "--model", "overdamped"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "sigma_x" in out and "0.01-0.05 s" in out


@pytest.mark.parametrize(
    "args",
    [
        ["preset:nope"],
        ["/no/such/file.toml"],
        ["preset:weak-noise", "--controller", "pid"],
        ["preset:weak-noise", "--friction", "dry"],
        ["preset:weak-noise", "--t-end", "0.0015"],
        ["preset:weak-noise", "--window", "2", "1"],
        ["preset:weak-noise", "--t-end", "0.01", "--dt", "3e-4"],
    ],
)
def test_bad_input_one_line_exit_2(args, capsys):
    rc = main(["simulate", *args, "--json"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("nanofb simulate: error:") and "\n" not in err and "Traceback" not in err


def test_bad_number_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "preset:weak-noise", "--paths", "0"])
    assert exc.value.code == 2
    assert "--paths" in capsys.readouterr().err
