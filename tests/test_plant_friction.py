"""``[plant] friction``: read from the design file, written back, the simulator's default, bad input,
and the screen's velocity item (it applies only where friction is nonlinear in v)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from nanofb import PRESETS, loads_design
from nanofb._design_file import design_to_toml
from nanofb._params import DesignError
from nanofb._presets import example_toml
from nanofb.cli import main
from nanofb.design._screen import Candidate, predict
from nanofb.sim import simulate

QUIET = PRESETS["weak-noise-quiet"]


def _with(friction: str):
    return replace(QUIET, plant=replace(QUIET.plant, friction=friction))


@pytest.mark.parametrize("law", ["smooth", "paper", "linear"])
def test_the_key_round_trips_through_the_file_writers(law):
    d = _with(law)
    assert loads_design(design_to_toml(d)) == d
    assert loads_design(example_toml(d)) == d
    assert ("friction" in design_to_toml(d)) == (law != "smooth")  # the default is not written


def test_the_simulator_applies_the_design_s_law_by_default():
    res = simulate(_with("linear"), t_end=0.01, n_paths=1, progress=False)
    assert res.ds.attrs["friction"] == "linear"
    assert loads_design(res.ds.attrs["design_toml"]).plant.friction == "linear"  # provenance
    assert simulate(_with("linear"), t_end=0.01, n_paths=1, progress=False,
                    friction="smooth").ds.attrs["friction"] == "smooth"  # an explicit choice wins


def test_bad_friction_is_one_line_and_exit_2(tmp_path, capsys):
    with pytest.raises(DesignError, match="plant.friction"):
        replace(QUIET.plant, friction="coulomb")
    bad = tmp_path / "bad.toml"
    bad.write_text(design_to_toml(QUIET).replace("[plant]\n", '[plant]\nfriction = "coulomb"\n'),
                   encoding="utf-8")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "plant.friction" in err and "Traceback" not in err


def test_check_drops_the_velocity_condition_under_linear_friction():
    from nanofb.check import check_design

    assert "weak_noise_velocity" in check_design(QUIET).names()
    assert "weak_noise_velocity" not in check_design(_with("linear")).names()


def test_the_velocity_item_applies_only_to_a_nonlinear_law():
    """At the paper's noise sigma_v is the thermal 1.7e4 nm/s >> v*: the smooth law's item rejects
    the candidate; under linear friction the item is absent and sigma_x alone is judged."""
    cand = Candidate("kalman", True, 1e-5, 100.0, 10100.0)
    hot = replace(QUIET.plant, D_xi=0.01)
    smooth = predict(replace(QUIET, plant=hot), cand)
    linear = predict(replace(QUIET, plant=replace(hot, friction="linear")), cand)
    spec = QUIET.spec_or_default
    rs, rl = smooth.ratios(spec, QUIET), linear.ratios(spec, QUIET)
    assert rs["velocity_noise"] > 1e3 and "velocity_noise" not in rl
    assert rl["sigma_x"] == pytest.approx(rs["sigma_x"]) and linear.score(spec, QUIET) < 1.0
    assert json.dumps(rl)  # plain floats
