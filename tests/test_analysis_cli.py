"""``nanofb region`` and ``nanofb design`` from the command line."""

import json

import pytest

from nanofb import load_design
from nanofb.check import check_design
from nanofb.cli import main


def test_region_writes_plot_and_json(tmp_path, capsys):
    out = tmp_path / "region.png"
    rc = main(["region", "preset:paper-uncertain", "--x", "k_x:0:1000:25", "--y", "k_I:1e-2:1e12:20", "--log",
               "-o", str(out), "--json", "--mc-samples", "50", "--no-progress"])
    assert rc == 0 and out.stat().st_size > 10_000
    doc = json.loads(capsys.readouterr().out)
    assert doc["y"]["log"] and not doc["x"]["log"] and doc["x"]["unit"] == "N/m"
    assert doc["robust_phase"] == "independent" and doc["monte_carlo"]["exact_stable_mc_unstable"] == 0
    kinds = {c["kind"] for c in doc["curves"]}
    assert {"nominal", "paper", "robust", "robust-locked"} <= kinds


def test_region_text_output(capsys):
    rc = main(["region", "preset:paper-feedback", "--x", "k_x:0:50:5", "--y", "gamma_ft:0:2:3",
               "--no-progress"])
    assert rc == 0
    assert "nominal_stable_fraction" in capsys.readouterr().out


@pytest.mark.parametrize("args,msg", [
    (["--x", "k_x:0:50", "--y", "k_I:1:2:3"], "NAME:MIN:MAX:N"),
    (["--x", "m:0:50:3", "--y", "k_I:1:2:3"], "unknown axis"),
    (["--x", "k_x:5:1:3", "--y", "k_I:1:2:3"], "MIN < MAX"),
    (["--x", "k_x:0:5:3", "--y", "k_x:1:2:3"], "must differ"),
    (["--x", "k_x:0:5:3", "--y", "k_I:0:2:3", "--ylog"], "MIN > 0"),
])
def test_region_bad_axes_exit_2_with_one_line(args, msg, capsys):
    rc = main(["region", "preset:paper-feedback", *args])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1


def test_region_bad_design_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nk_c = 1\n")
    rc = main(["region", str(bad), "--x", "k_x:0:5:3", "--y", "k_I:1:2:3"])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.toml" in err and len(err.strip().splitlines()) == 1


def test_design_writes_a_file_that_check_accepts(tmp_path, capsys):
    out = tmp_path / "designed.toml"
    rc = main(["design", "examples/weak-noise-quiet-design.toml", "-o", str(out), "--objective", "variance",
               "--bounds", "k_x:1:1e6", "--bounds", "k_I:1:1e4", "--json", "--no-progress"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["success"]
    assert main(["check", str(out)]) == 0  # the written design passes the gate, sampled loop included
    c = check_design(load_design(out))
    assert c.all_passed and c["sampled_loop_stable"].lhs < 1.0
    # the continuous optimum k_x = 1e6 N/m (variance falls with k_x) is sampled-unstable: screened out
    assert doc["gains"]["k_x"] < 1e6
    assert not check_design(load_design(out).with_gains(k_x=1e6))["sampled_loop_stable"].passed


def test_design_names_the_sampled_conditions_it_cannot_meet(tmp_path, capsys):
    """paper-feedback: the window filter at Ts = 1 ms is sampled-unstable at every gain of the box."""
    out = tmp_path / "designed.toml"
    rc = main(["design", "preset:paper-feedback", "-o", str(out), "--bounds", "k_x:0:3000",
               "--bounds", "k_I:1e-3:1e10", "--json", "--no-progress"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and not doc["success"]
    unmet = {x["name"] for x in doc["conditions"] if x["adjustable"] and not x["passed"]}
    assert unmet == {"sampled_loop_stable", "settled_loop_map_stable"}
    assert "sampled_loop_stable" in doc["message"]
    c = check_design(load_design(out))
    assert {x.name for x in c.failed} >= unmet | {"weak_noise_velocity"}  # what nanofb check says
    assert any(x["name"] == "weak_noise_velocity" and x["need"] for x in doc["conditions"])


def test_design_exit_1_when_conditions_conflict(tmp_path, capsys):
    rc = main(["design", "preset:paper-feedback", "-o", str(tmp_path / "x.toml"),
               "--vary", "k_x,k_I,T,gamma_ft", "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 1 and "still fail" in out


def test_design_bad_bounds_exit_2(tmp_path, capsys):
    rc = main(["design", "preset:paper-feedback", "-o", str(tmp_path / "x.toml"), "--bounds", "k_x:1"])
    assert rc == 2 and "NAME:MIN:MAX" in capsys.readouterr().err


def test_design_bounds_take_units(tmp_path, capsys):
    from nanofb.cli._design import _bounds

    assert _bounds("k_x:10 N/m:3 kN/m") == ("k_x", (10.0, 3000.0))
    assert _bounds("k_I:1 mN/(m*s):2e3 N/(m*s)") == ("k_I", (1e-3, 2e3))
    assert _bounds("T:10 ms:0.1 s") == ("T", (0.01, 0.1))
    assert _bounds("k_I:1e-3:1e10") == ("k_I", (1e-3, 1e10))  # bare numbers: the gain's SI unit
    rc = main(["design", "preset:paper-feedback", "-o", str(tmp_path / "x.toml"),
               "--bounds", "k_x:1 nm:3 N/m"])
    err = capsys.readouterr().err
    assert rc == 2 and "--bounds" in err and "wrong dimension" in err and len(err.strip().splitlines()) == 1
