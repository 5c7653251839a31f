"""``nanofb check``'s sampled-data conditions and ``nanofb region --sampled``."""

import json
from pathlib import Path

from nanofb import PRESETS, load_design
from nanofb.analysis import check_sampled, sampled_loop, settled_loop_map
from nanofb.check import WINDOW_CONDITIONS, check_design
from nanofb.cli import main

DESIGNED = Path(__file__).resolve().parents[1] / "examples" / "weak-noise-quiet-design.toml"


def test_sampled_loop_stable_is_the_spectral_radius_of_the_designs_controller():
    d = load_design(DESIGNED)
    res = check_sampled(d)
    c = res["sampled_loop_stable"]
    r = sampled_loop(d, estimator=d.controller.estimator, feedforward=d.controller.feedforward, n_phases=8,
                     periodic=False, covariance=False)
    assert c.lhs == r.spectral_radius and c.passed == (r.spectral_radius < 1) and c.passed
    assert res.all_passed
    names = {cc.name for cc in res.conditions}
    assert not names & WINDOW_CONDITIONS and "settled_loop_map_stable" not in names


def test_the_settled_map_is_added_where_weak_noise_velocity_fails():
    hot = PRESETS["paper-feedback"]
    assert not check_design(hot)["weak_noise_velocity"].passed
    c = check_sampled(hot)["settled_loop_map_stable"]
    assert c.lhs == settled_loop_map(hot).spectral_radius and not c.passed
    assert WINDOW_CONDITIONS <= {cc.name for cc in check_design(hot).conditions}  # paper estimator: kept


def test_region_sampled_cli(capsys):
    code = main(["region", str(DESIGNED), "--sampled", "--x", "k_x:1:1000:4", "--y", "Ts:1e-6:1e-4:3",
                 "--log", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["estimator"] == "kalman" and doc["y"]["name"] == "Ts" and doc["y"]["unit"] == "s"
    assert main(["region", str(DESIGNED), "--x", "k_x:1:1000:4", "--y", "Ts:1e-6:1e-4:3"]) == 2
    assert "--y" in capsys.readouterr().err
