"""The notebooks' "design and validate" button, driven without a browser."""

import pytest

from nanofb.tuning import GainTuner, RegionGrid


@pytest.fixture(scope="module")
def tuner():
    t = GainTuner("weak-noise-quiet", grid=RegionGrid(n=5), live_sim=False, sim_t_end=0.01,
                  ensemble_t_end=0.05, ensemble_paths=2, progress=False)
    return t


def test_the_button_designs_and_validates_the_chosen_preset_with_progress(tuner):
    tuner.design_panel.button.click()
    res = tuner.design_panel.result
    assert res is not None and res.validated and res.design.name == "weak-noise-quiet"
    lines = tuner.design_panel.lines
    assert lines[0].startswith("screening") and any("final validation" in s for s in lines)
    assert "VALIDATED" in tuner.design_panel.out.value and "N/m" in tuner.design_panel.out.value
    assert not tuner.design_panel.button.disabled


def test_a_failing_search_is_shown_not_raised(tuner, monkeypatch):
    import nanofb.tuning._design_panel as panel

    def boom(*args, **kwargs):
        raise ValueError("no luck")

    monkeypatch.setattr(panel, "design_validate", boom)
    tuner.design_panel.button.click()  # the guarded callback reports it
    assert "no luck" in tuner.status.value and isinstance(tuner.last_error, ValueError)
    assert not tuner.design_panel.button.disabled


def test_the_runs_use_a_designs_causal_estimator_by_default():
    from pathlib import Path

    from nanofb import load_design

    d = load_design(Path(__file__).resolve().parents[1] / "examples" / "weak-noise-quiet-design.toml")
    t = GainTuner(d, grid=RegionGrid(n=3), live_sim=False, sim_t_end=0.01, progress=False)
    assert t.controller.value == "kalman"
    assert GainTuner("paper-feedback", grid=RegionGrid(n=3), live_sim=False, sim_t_end=0.01,
                     progress=False).controller.value == "paper"
