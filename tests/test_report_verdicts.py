"""Verdict logic of the report's new sections, on synthetic inputs (no simulation).

Per-regime trajectory verdicts (``nanofb.report._regimes``), the noise bracket of the paper's figure
(``_noise_section``), the estimator's agreement rule (``_estimator_section``) and the numbered
conclusions and the streamed writer of ``report.md`` (``_markdown``).
"""

import math

import pytest

from nanofb import PRESETS
from nanofb.report._estimator_section import explained
from nanofb.report._markdown import conclusion_lines, write_report
from nanofb.report._noise_section import NOISE_PLAN, NOISE_PLAN_QUICK, effective_noise, figure_verdicts
from nanofb.report._regimes import (
    LINEAR_FRICTION,
    NOISE_REGIMES,
    RegimeCell,
    fd_temperature,
    regime_design,
    regime_run_size,
    slip_verdict,
    suppression_verdict,
    tracking_verdict,
)
from nanofb.validate import STICK_SLIP_THRESHOLD, StickSlip


def _st(index: float, floor: float) -> StickSlip:
    """A criterion as :func:`nanofb.validate.stick_slip` builds it from its index and floor."""
    present = None if 3.0 * floor >= STICK_SLIP_THRESHOLD else bool(index > STICK_SLIP_THRESHOLD)
    return StickSlip(index=index, stuck_fraction=0.0, force_peak_to_peak=0.0, noise_floor=floor,
                     present=present, threshold=STICK_SLIP_THRESHOLD, window_s=(0.0, 1.0))


SLIPS, SMOOTH, NOISY = _st(16.0, 0.0), _st(1.2, 0.0), _st(800.0, 250.0)


def test_slip_verdict_is_not_checkable_only_when_noise_dominated():
    assert slip_verdict(SLIPS, expect_present=True) == "reproduced"
    assert slip_verdict(SMOOTH, expect_present=True) == "differs"
    assert slip_verdict(SMOOTH, expect_present=False) == "reproduced"
    assert slip_verdict(SLIPS, expect_present=False) == "differs"
    assert slip_verdict(NOISY, expect_present=True) == "not checkable"
    assert slip_verdict(NOISY, expect_present=False) == "not checkable"
    assert slip_verdict(None, expect_present=False) == "differs"  # every path stopped is a decision
    # the floor alone decides checkability: just below 2/3 of the threshold it decides
    assert slip_verdict(_st(1.5, 0.66), expect_present=False) == "reproduced"
    assert slip_verdict(_st(1.5, 0.67), expect_present=False) == "not checkable"


def test_suppression_needs_open_loop_slips_and_feedback_without():
    assert suppression_verdict(SLIPS, SMOOTH) == "reproduced"
    assert suppression_verdict(SLIPS, SLIPS) == "differs"
    assert suppression_verdict(SMOOTH, SMOOTH) == "differs"  # nothing to suppress
    assert suppression_verdict(SLIPS, None) == "differs"  # the feedback's paths were stopped
    assert suppression_verdict(NOISY, NOISY) == "not checkable"
    assert suppression_verdict(NOISY, SLIPS) == "differs"  # the feedback slips: decided whatever the noise
    assert suppression_verdict(SLIPS, NOISY) == "not checkable"


def test_tracking_needs_small_error_and_no_slips():
    a = PRESETS["paper-uncertain"].true_plant().a
    assert tracking_verdict(0.2 * a, a, SMOOTH) == "reproduced"
    assert tracking_verdict(-0.2 * a, a, SLIPS) == "differs"
    assert tracking_verdict(0.3 * a, a, SMOOTH) == "differs"
    assert tracking_verdict(0.3 * a, a, NOISY) == "differs"  # the error decides, whatever the noise
    assert tracking_verdict(0.1 * a, a, NOISY) == "not checkable"
    assert tracking_verdict(None, a, SMOOTH) == "differs"
    assert tracking_verdict(math.nan, a, SMOOTH) == "differs"


def test_regime_designs_change_only_the_noise():
    d = PRESETS["paper-feedback"]
    nf, weak = regime_design(d, "noise-free"), regime_design(d, "weak noise")
    assert (nf.plant.D_xi, nf.plant.D_eta) == (0.0, 0.0)
    assert weak.plant.D_xi == PRESETS["weak-noise"].plant.D_xi and weak.plant.D_eta == d.plant.D_eta
    for x in (nf, weak):
        assert x.controller == d.controller and x.motion == d.motion and x.initial == d.initial
    assert regime_design(d, "paper noise") is d
    with pytest.raises(ValueError, match="unknown regime"):
        regime_design(d, "loud")
    with pytest.raises(ValueError):
        RegimeCell("loud", "reproduced", "")
    assert NOISE_REGIMES == ("noise-free", "weak noise", "paper noise", LINEAR_FRICTION)


def test_linear_friction_regime_changes_only_the_friction_law():
    from dataclasses import replace

    from nanofb.validate import RunSettings

    for name in ("paper-feedback", "paper-uncertain", "paper-open-loop-stickslip", "paper-open-loop-smooth"):
        d = PRESETS[name]
        lin = regime_design(d, LINEAR_FRICTION)
        assert d.plant.friction == "smooth" and lin.plant.friction == "linear"
        assert replace(lin.plant, friction=d.plant.friction) == d.plant  # the paper's D_xi and D_eta kept
        assert (lin.controller, lin.motion, lin.initial, lin.uncertainty) == (
            d.controller, d.motion, d.initial, d.uncertainty)
        assert lin.name != d.name  # its runs are cached apart from the smooth law's
    s = RunSettings.for_mode(quick=False)
    assert regime_run_size(LINEAR_FRICTION, s, "sticky") == {"t_end": 20.0}  # past the ~8 s pinned start
    assert regime_run_size(LINEAR_FRICTION, replace(s, t_end=30.0), "feedback") == {"t_end": 30.0}
    with pytest.raises(ValueError, match="friction"):
        RegimeCell(LINEAR_FRICTION, "reproduced", "", "viscous")


def test_fd_temperature_inverts_the_design_files_temperature_key():
    # independent references: SI by hand, and `[plant] temperature`, which sets D_xi = 2 k_B T F_f1/v*
    import re

    from nanofb import loads_design
    from nanofb._design_file import design_to_toml

    fb = PRESETS["paper-feedback"]
    T_paper = fd_temperature(fb.plant, fb.motion.v_star)
    assert T_paper == pytest.approx(0.01 * 3.0 / (2 * 1.0 * 1.380649e-23 * 1e18), rel=1e-12)
    assert 1000 < T_paper < 1100  # MODEL.md trap 9: "about 1000 K"
    text = re.sub(r"(?m)^D_xi = .*$", 'friction = "linear"\ntemperature = "300 K"', design_to_toml(fb))
    at300 = loads_design(text)
    assert fd_temperature(at300.plant, at300.motion.v_star) == pytest.approx(300.0, rel=1e-12)
    assert at300.plant.D_xi == pytest.approx(2.8e-3, rel=0.02)  # MODEL.md: 300 K gives 2.8e-3 nN^2 s


def test_linear_regime_verdicts_use_the_same_logic():
    # the decisions of the measured linear-friction runs (20 paths x 20 s, seed 0): index, floor -> verdict
    sticky, smooth, fb = _st(2.33, 0.364), _st(1.54, 0.151), _st(2.74, 0.376)
    assert slip_verdict(smooth, expect_present=False) == "reproduced"
    assert slip_verdict(sticky, expect_present=True) == "reproduced"
    assert suppression_verdict(sticky, fb) == "differs"  # the `paper` controller still slips
    a = PRESETS["paper-uncertain"].true_plant().a
    assert tracking_verdict(0.6, a, _st(2.42, 0.369)) == "differs"
    # with 5 paths the 15 nN floor grows by sqrt(20/5) and the criterion no longer decides
    assert slip_verdict(_st(2.33, 0.364 * 2), expect_present=True) == "not checkable"


def test_figure_verdicts_and_bracket():
    smooth = {1e-9: 0, 1e-8: 0, 1e-7: 0, 3e-7: 1, 1e-2: -1}
    sticky = {1e-9: 1, 1e-7: 1, 1e-2: -1}
    v = figure_verdicts(smooth, sticky)
    assert v == {1e-9: True, 1e-7: True, 3e-7: False, 1e-2: None}  # 1e-8: sticky not run, undecided
    eff = effective_noise(v)
    assert (eff["below"], eff["above"]) == (1e-7, 3e-7)
    assert eff["estimate"] == pytest.approx(math.sqrt(1e-7 * 3e-7))
    assert eff["factor"] == pytest.approx(math.sqrt(3.0))
    assert eff["sqrt_estimate"] == pytest.approx(eff["estimate"] ** 0.5)
    # a failure below an appearance closes the bracket there (the figure must hold at every smaller D)
    eff2 = effective_noise({1e-9: True, 1e-8: False, 1e-7: True})
    assert (eff2["below"], eff2["above"]) == (1e-9, 1e-8)
    assert effective_noise({1e-9: True})["above"] is None
    assert effective_noise({1e-9: None})["below"] is None
    # the sticky case's own contradiction suffices
    assert figure_verdicts({}, {1e-5: 0}) == {1e-5: False}


def test_noise_plans_are_consistent():
    for plan in (NOISE_PLAN, NOISE_PLAN_QUICK):
        for name in ("smooth", "sticky", "paper"):
            t_end, (w0, w1) = plan.size(name)
            assert 0 < w0 < w1 == t_end
    assert len(NOISE_PLAN_QUICK.smooth) < len(NOISE_PLAN.smooth)
    # the quick bracket is decided at values of both grids or by the smooth case alone
    assert set(NOISE_PLAN_QUICK.sticky) <= set(NOISE_PLAN_QUICK.smooth)


def test_explained_adds_three_standard_errors():
    assert explained(-3.1, 0.0, -3.6, 0.77)
    assert not explained(-2.8, 0.0, -3.6, 0.77)
    assert explained(-2.8, 0.02, -3.6, 0.77)
    assert explained(-3.1, math.nan, -3.6, 0.77)


def test_conclusions_are_numbered_links_and_at_most_ten():
    lines = conclusion_lines([("First.", "regimes"), ("Second.", "noise")])
    assert lines == ["1. First. [(section)](#regimes)", "2. Second. [(section)](#noise)"]
    with pytest.raises(ValueError, match="at most ten"):
        conclusion_lines([("x", "y")] * 11)


def test_the_report_is_its_sections_a_blank_line_apart(tmp_path):
    path = tmp_path / "report.md"
    sections = iter(["# Title\n\nintro", "## A\n\n| x |", "## Runs\n"])  # consumed one at a time
    assert write_report(path, sections) == path
    assert path.read_text(encoding="utf-8") == "# Title\n\nintro\n\n## A\n\n| x |\n\n## Runs\n"


def test_a_failing_section_leaves_the_old_report(tmp_path):
    path = tmp_path / "report.md"
    path.write_text("old", encoding="utf-8")

    def sections():
        yield "## first"
        raise RuntimeError("section failed")

    with pytest.raises(RuntimeError, match="section failed"):
        write_report(path, sections())
    assert path.read_text(encoding="utf-8") == "old" and [p.name for p in tmp_path.iterdir()] == ["report.md"]
