"""The run cache of validate/reproduce keys on every argument that changes a result."""

import numpy as np
import pytest

from nanofb import PRESETS
from nanofb.validate import Runner, RunSettings


@pytest.fixture
def runner():
    return Runner(RunSettings(n_paths=3, t_end=0.02, seed=1, progress=False))


def test_same_arguments_hit_the_cache(runner):
    d = PRESETS["weak-noise"]
    a = runner.run(d, "ideal")
    assert runner.run(d, "ideal") is a
    assert runner.run(d, "ideal", n_paths=3, t_end=0.02) is a  # the settings' values, spelled out
    assert len(runner.log) == 1


def test_every_result_changing_argument_is_in_the_key(runner):
    """Each of these returned the first ensemble under the old key (design name, controller)."""
    d = PRESETS["weak-noise"]
    a = runner.run(d, "ideal")
    more = runner.run(d, "ideal", n_paths=4)
    assert more.ds.sizes["path"] == 4
    longer = runner.run(d, "ideal", t_end=0.04)
    assert longer.ds["time"].values[-1] == pytest.approx(0.04)
    finer = runner.run(d, "ideal", save_every=d.controller.sample_period)
    assert finer.ds.sizes["time"] != a.ds.sizes["time"]
    same_name = d.with_gains(k_x=2.0)  # other values, same name
    assert same_name.name == d.name
    other = runner.run(same_name, "ideal")
    assert not np.array_equal(other.ds["u"].values, a.ds["u"].values)
    paper = runner.run(d, "paper")
    assert paper.ds.attrs["controller"] == "paper"
    seeded = Runner(RunSettings(n_paths=3, t_end=0.02, seed=2, progress=False)).run(d, "ideal")
    assert not np.array_equal(seeded.ds["x"].values, a.ds["x"].values)
    assert len({id(r) for r in (a, more, longer, finer, other, paper)}) == 6
    assert len(runner.log) == 6


def test_the_key_spells_out_the_defaults(runner):
    d = PRESETS["weak-noise"]
    key = runner.key(d, "ideal")
    assert key[:5] == (d, "ideal", 3, 0.02, 1)
    assert key == runner.key(d, "ideal", n_paths=3, t_end=0.02)
    assert key != runner.key(d.with_gains(k_I=2.0), "ideal")
