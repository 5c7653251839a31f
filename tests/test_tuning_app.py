"""GainTuner wiring, driven without a browser (widget values set, buttons clicked)."""

import numpy as np
import pytest

from nanofb import PRESETS, load_design
from nanofb.tuning import GainTuner, RegionGrid

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tuner():
    return GainTuner("paper-uncertain", grid=RegionGrid(n=7), live_sim=False, sim_t_end=0.1,
                     ensemble_t_end=0.05, ensemble_paths=2, progress=False)


def test_initial_state_shows_every_panel(tuner):
    assert tuner.design == PRESETS["paper-uncertain"]
    assert tuner.check.names() == tuple(r for r in tuner.check.names())
    assert tuner.table.value.count("<tr class=") == len(tuner.check.conditions)
    for k in ("region", "poles"):
        assert bytes(tuner.images[k].value[:8]) == PNG
    assert tuner.uncertain.value is True
    assert set(tuner.timings) == {"check", "poles", "region"}
    assert "nanofb-error" not in tuner.status.value
    for name, slider in tuner.sliders.items():
        assert slider.value == pytest.approx(getattr(tuner.design.controller, name))


def test_slider_moves_update_design_check_and_marker(tuner):
    tuner.sliders["k_x"].value = 40.0
    assert tuner.design.controller.k_x == 40.0 and tuner.design.name == "paper-uncertain-tuned"
    # the check table is that of the new design (the nominal k_I bound grows with k_c + k_x)
    p, v = tuner.design.plant, tuner.design.motion.v_star
    assert tuner.check["kI_nominal"].rhs == pytest.approx(p.F_f1 * (p.k_c + 40.0) / (p.m * v))
    assert tuner.region.design_point == (40.0, tuner.design.controller.k_I)
    blits = tuner.region_view.blits
    tuner.sliders["k_I"].value = 1e3
    assert tuner.region_view.blits == blits + 1
    assert tuner.poles.nominal.real.max() < 0


def test_uncertainty_box_and_invalid_values(tuner):
    tuner.uncertain.value = False
    assert tuner.design.uncertainty is None and "kI_robust" not in tuner.check.names()
    tuner.uncertain.value = True
    tuner.box["Dk_c"].value = -5.0  # true k_c = -4: rejected, shown, no exception
    assert "nanofb-error" in tuner.status.value and "uncertainty.Dk_c" in tuner.status.value
    assert tuner.design.uncertainty.Dk_c != -5.0
    tuner.box["Dk_c"].value = 0.1
    assert "nanofb-error" not in tuner.status.value and tuner.design.uncertainty.Dk_c == 0.1


def test_preset_switch_loads_gains_and_uncertainty(tuner):
    tuner.preset.value = "paper-feedback"
    assert tuner.design == PRESETS["paper-feedback"]
    assert tuner.uncertain.value is False
    assert tuner.sliders["k_x"].value == PRESETS["paper-feedback"].controller.k_x
    tuner.preset.value = "paper-uncertain"
    assert tuner.design == PRESETS["paper-uncertain"]


def test_buttons_run_save_and_snapshot(tuner, tmp_path):
    tuner.run_button.click()
    assert tuner.sim is not None and bytes(tuner.images["sim"].value[:8]) == PNG
    assert tuner.sim.result.ds.attrs["design"] == tuner.design.name
    tuner.save_path.value = str(tmp_path / "mine.toml")
    tuner.save_button.click()
    assert load_design(tmp_path / "mine.toml") == tuner.design
    assert "saved" in tuner.save_status.value
    tuner.save_path.value = str(tmp_path / "mine.txt")
    tuner.save_button.click()
    assert "nanofb-error" in tuner.save_status.value
    tuner.preset.value = "weak-noise"
    tuner.ensemble_button.click()
    assert tuner.ensemble.ds.sizes["path"] == 2 and bytes(tuner.images["ensemble"].value[:8]) == PNG
    assert "paths" in tuner.ensemble_text.value
    fig = tuner.snapshot()
    assert len(fig.axes) >= 4
    bundle = tuner._repr_mimebundle_()
    assert "application/vnd.jupyter.widget-view+json" in bundle


def test_live_sim_follows_the_sliders():
    t = GainTuner("paper-feedback", grid=RegionGrid(n=5), live_sim=True, sim_t_end=0.05, progress=False)
    first = t.sim.error.copy()
    t.sliders["k_x"].value = 50.0
    assert "sim" in t.timings and not np.array_equal(first, t.sim.error)


def test_set_design_accepts_a_design_outside_the_presets():
    from dataclasses import replace

    t = GainTuner("paper-feedback", grid=RegionGrid(n=5), live_sim=False, progress=False)
    mine = replace(PRESETS["paper-feedback"], name="mine").with_gains(k_x=12.0)
    t.set_design(mine)
    assert t.preset.value == "mine" and "mine" in t.preset.options
    assert t.design == mine and t.sliders["k_x"].value == 12.0
    t.preset.value = "paper-feedback"
    assert t.design == PRESETS["paper-feedback"]
    t.preset.value = "mine"
    assert t.design == mine


def test_without_ipywidgets_the_tuner_names_the_extra(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ipywidgets(name, *args, **kwargs):
        if name == "ipywidgets" or name.startswith("ipywidgets."):
            raise ModuleNotFoundError("No module named 'ipywidgets'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ipywidgets)
    with pytest.raises(ImportError, match=r'pip install "nanofb\[notebook\]"'):
        GainTuner("paper-feedback")


def test_the_tuner_runs_the_designs_own_estimator():
    t = GainTuner("paper-feedback", live_sim=False, progress=False)
    assert t.controller.value == t.design.controller.estimator == "paper"
