"""One run-settings object: the cost pre-flight and the run read the same settings; early stop; CLI."""

import dataclasses
import json

import pytest

from nanofb import PRESETS, load_design
from nanofb._params import DesignError
from nanofb.cli import main
from nanofb.sim import (
    CONTROLLERS,
    FRICTION_LAWS,
    SCHEMES,
    SimSettings,
    StepControl,
    design_controller,
    simulate,
    simulation_cost,
)
from nanofb.sim._ensemble import pilot_refinement
from nanofb.sim._step_choice import default_dt
from nanofb.validate import validate_design

PAPER = PRESETS["paper-feedback"]  # the paper's noise: the smooth law makes the tip hot, the linear one not
QUIET = "examples/weak-noise-quiet-design.toml"


@pytest.mark.parametrize("friction", list(FRICTION_LAWS))
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_cost_estimate_and_run_take_the_same_step(friction, scheme):
    kw = dict(controller="ideal", t_end=2 * PAPER.controller.sample_period, n_paths=2, friction=friction,
              scheme=scheme, progress=False)
    cost = simulation_cost(PAPER, **kw)
    res = simulate(PAPER, **kw)
    assert cost.dt == res.ds.attrs["dt"]
    assert SimSettings.resolve(PAPER, **kw).dt == res.ds.attrs["dt"]


def test_the_step_depends_on_the_friction_law():
    """What made the old estimate wrong: its step ignored the law (``default_dt`` is the smooth law's)."""
    Ts = PAPER.controller.sample_period
    dts = {f: SimSettings.resolve(PAPER, controller="ideal", friction=f).dt for f in FRICTION_LAWS}
    assert dts["smooth"] == default_dt(PAPER, Ts)
    assert dts["linear"] == Ts / 10 and dts["smooth"] < dts["linear"] / 100


def test_settings_are_frozen_keyword_only_and_self_validating():
    s = SimSettings.resolve(PAPER, t_end=0.01, n_paths=3, seed=4)
    assert (s.Ts, s.n_samples, s.n_sub) == (PAPER.controller.sample_period, 10, round(s.Ts / s.dt))
    assert s.controller is design_controller(**PAPER.controller.choice())
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.dt = 1.0
    with pytest.raises(TypeError):
        SimSettings(s.controller, s.compiled)  # keyword-only
    with pytest.raises(DesignError, match="dt"):
        dataclasses.replace(s, dt=s.dt * 0.7, choice=dataclasses.replace(s.choice, dt=s.dt * 0.7))
    with pytest.raises(DesignError, match="t_end"):
        SimSettings.resolve(PAPER, t_end=1.5 * PAPER.controller.sample_period)
    with pytest.raises(TypeError, match="unexpected keyword"):
        SimSettings.resolve(PAPER, n_path=3)
    with pytest.raises(TypeError, match="not both"):
        simulate(PAPER, s, n_paths=2)


def test_simulate_with_settings_equals_simulate_with_keywords():
    kw = dict(controller="paper", t_end=0.02, n_paths=2, seed=3, progress=False, step=StepControl())
    a = simulate(PAPER, **kw)
    b = simulate(PAPER, SimSettings.resolve(PAPER, **kw))
    for name in ("x", "v", "u", "xhat"):
        assert (a.ds[name].values == b.ds[name].values).all()
    assert a.ds.attrs["dt"] == b.ds.attrs["dt"] and b.ds.attrs["controller"] == "paper"


def test_validation_stops_when_every_path_of_a_run_diverged():
    """``ideal`` passes the true position to a loop that the paper's noise throws off (docs/simulator.md)."""
    d = PRESETS["paper-uncertain"]
    r = validate_design(d, controller="ideal", n_paths=3, t_end=0.2, progress=False, samples=1, max_corners=2)
    assert not r.all_passed
    assert len(r.runs) == 1 and [c.name for c in r.check.conditions] == ["no_divergence"]
    assert r.stopped.startswith("stopped early: every path of 'paper-uncertain' (the nominal plant) failed")
    assert "diverged" in r.stopped and "3 further runs not made" in r.stopped
    assert r.stopped in r.summary_line() and r.to_dict()["stopped"] == r.stopped


def test_cli_simulate_uses_the_design_estimator(capsys):
    design = load_design(QUIET)
    assert design.controller.estimator == "kalman" and CONTROLLERS["kalman"].compiled is not None
    rc = main(["simulate", QUIET, "--paths", "2", "--t-end", "0.001", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "kalman"
    rc = main(["simulate", QUIET, "--controller", "paper", "--paths", "2", "--t-end", "0.001", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "paper"


def test_the_pilot_measures_the_refinement_the_run_takes():
    """A stiff lattice (2 pi F_f2/a = 2.4e4 N/m) refines each base step some 250 times (bench_preflight)."""
    d = dataclasses.replace(PAPER, plant=dataclasses.replace(PAPER.plant, F_f2=1e3))
    s = SimSettings.resolve(d, controller="paper", t_end=2 * PAPER.controller.sample_period, n_paths=2,
                            progress=False)
    measured = pilot_refinement(d, s)
    res = simulate(d, s)
    actual = float(res.ds["steps"].sum()) / (s.n_paths * s.n_samples * s.n_sub)
    assert actual > 20 and 1 / 3 < measured / actual < 3
    assert s.cost(d, refinement=measured).seconds > 3 * s.cost(d).seconds
