"""End to end: ``reproduce --quick`` and ``validate`` on the example designs.

The checks are structural and of consistency: the report's numbers must be the
library's own (check_design, linear_prediction), each verdict must follow from
its row, and bad input must exit 2 with one line.
"""

import json
import re

import pytest

from nanofb import PRESETS, check_design
from nanofb.cli import main
from nanofb.report import PAPER_CLAIMS, reproduce
from nanofb.validate import linear_prediction, validate_design

VERDICTS = {"reproduced", "differs", "not checkable"}


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return reproduce(out=out, quick=True, seed=3, progress=False)


def test_report_files_and_structure(repro):
    text = repro.report.read_text()
    assert "QUICK MODE" in text
    for heading in ("## Conclusions", "## The paper's numbers against nanofb's",
                    "## The paper's trajectory claims, decided per noise regime",
                    "## The paper's effective noise",
                    "## Why the paper's estimator leaves a mean error and slips", "## What works",
                    "## Statistics at the paper's noise", "## `nanofb check` of the paper's designs",
                    "## Stability regions", "## Weak-noise regime", "## Sampled-data effects", "## Runs"):
        assert heading in text, heading
    for name, path in repro.figures.items():
        assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"]({path.name})" in text, name
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)  # a diverged path never reaches the report


def test_sampled_data_numbers_are_the_librarys(repro):
    from nanofb.analysis import settled_loop_map
    from nanofb.report._sampled_section import HOT_TIP_PATHS

    fb = PRESETS["paper-feedback"]
    extra = repro.extra["sampled_data"]
    for g, v in extra["hot_tip"].items():
        assert v["predicted_radius"] == settled_loop_map(fb.with_gains(k_x=g * fb.plant.k_c)).spectral_radius
        if v["predicted_radius"] > 1:
            assert v["status"] == {"diverged": HOT_TIP_PATHS}  # stopped and flagged, no NaN in the report
        else:
            assert v["status"] == {"ok": HOT_TIP_PATHS}
    assert extra["sampled_lattice_feedforward_ratio"] == check_design(fb)["sampled_lattice_feedforward"].ratio
    sim = repro.extra["weak_noise"]["sim"]
    assert set(sim) == {"weak-noise", "weak-noise-fast"}


def test_every_claim_has_a_row_with_a_verdict(repro):
    keys = [r.claim.key for r in repro.rows]
    assert sorted(keys) == sorted(c.key for c in PAPER_CLAIMS)
    for r in repro.rows:
        assert r.verdict in VERDICTS
        assert f"**{r.verdict}**" in repro.report.read_text()


def test_numbers_are_the_librarys(repro):
    lin = linear_prediction(PRESETS["paper-feedback"])
    assert repro.row("sigma_x_formula").computed == f"{lin['sigma_x_paper_nm']:.3g} nm"
    assert repro.row("sigma_v_formula").computed == f"{lin['sigma_v_paper_nm_per_s']:.3g} nm/s"
    chk = check_design(PRESETS["paper-uncertain"])
    dx = chk["uncertainty_delta_x"]
    assert repro.row("delta_x").verdict == ("reproduced" if dx.passed else "differs")
    assert f"{dx.lhs:.3g} N/m" in repro.row("delta_x").computed
    kI = check_design(PRESETS["paper-feedback"])["kI_nominal"]
    assert f"{kI.rhs:.3g}" in repro.row("kI_nominal").computed
    for name, res in repro.checks.items():
        assert res.to_dict() == check_design(PRESETS[name]).to_dict()


def test_stationary_statistics_match_the_runs(repro):
    for label, st in repro.extra["stationary"].items():
        assert st["n_paths"] >= 2, label
        assert st["sigma_x_nm"] >= 0 and st["sigma_x_se_nm"] >= 0


def test_reproduce_bad_seed_exits_2(capsys, tmp_path):
    assert main(["reproduce", "--quick", "--seed", "-1", "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--seed" in err


def test_validate_result_consistency():
    res = validate_design(PRESETS["weak-noise"], controller="ideal", n_paths=4, t_end=1.0, corners=False,
                          progress=False)
    names = [c.name for c in res.check.conditions]
    assert names[0] == "no_divergence"
    assert res.all_passed == all(c.passed for c in res.check.conditions)
    for c in res.check.conditions:
        if c.name == "sigma_x":
            assert c.passed == (c.lhs <= c.rhs)


def test_validate_cli_json_and_exit_code(capsys):
    code = main(["validate", "examples/weak-noise.toml", "--paths", "3", "--t-end", "0.5",
                 "--controller", "ideal", "--json", "--no-progress"])
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert set(doc) >= {"design", "all_passed", "conditions", "runs"}
    for c in doc["conditions"]:
        assert set(c) >= {"name", "passed", "lhs", "rhs", "unit", "ratio", "source"}
    assert code == (0 if doc["all_passed"] else 1)


def test_validate_bad_input_exits_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nk_c = 1\n")
    assert main(["validate", str(bad)]) == 2
    assert main(["validate", "examples/weak-noise.toml", "--controller", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("nanofb validate: error:") for line in err)


def test_validate_explains_hot_tip_divergence():
    d = PRESETS["paper-feedback"]
    res = validate_design(d, controller="ideal", n_paths=3, t_end=0.05, corners=False, progress=False)
    c = res.check["no_divergence"]
    assert not c.passed
    from nanofb.analysis import settled_loop_map

    assert f"grows by {settled_loop_map(d).spectral_radius:.3g} per sample" in c.description


# --- the per-regime verdicts, the noise sweep, the estimator and the conclusions (issue 12) --------------


def _quick_runner(seed=3):
    from nanofb.validate import Runner, RunSettings

    return Runner(RunSettings.for_mode(quick=True, seed=seed, progress=False))


def test_every_trajectory_claim_is_decided_somewhere(repro):
    from nanofb.report._regimes import NOISE_REGIMES, TRAJECTORY_CLAIMS

    text = repro.report.read_text()
    assert "## The paper's trajectory claims, decided per noise regime" in text
    rows = repro.extra["regimes"]
    assert [r.claim.key for r in rows] == list(TRAJECTORY_CLAIMS)
    numbers = repro.extra["regime_numbers"]
    for row in rows:
        assert [c.regime for c in row.cells] == list(NOISE_REGIMES)
        assert row.decided, row.claim.key  # never "not checkable" in every regime
        for c in row.cells:
            if c.verdict == "not checkable":  # only where the noise floor shown makes it undecidable
                slips = numbers[c.regime]["slip"]
                assert any(s is not None and s.present is None for s in slips.values())
                assert "undecidable" in c.computed and "noise floor" in c.computed
    # noise-free runs are deterministic: the criterion always decides there
    assert all(s.noise_floor == 0.0 for s in numbers["noise-free"]["slip"].values() if s is not None)


def test_regime_numbers_are_the_librarys(repro):
    from nanofb.report._regimes import index_text, regime_design, regime_run_size
    from nanofb.validate import stick_slip

    runner = _quick_runner()
    sticky = PRESETS["paper-open-loop-stickslip"]
    size = regime_run_size("noise-free", runner.settings, "sticky")
    res = runner.run(regime_design(sticky, "noise-free"), "open-loop", **size)
    st = stick_slip(res, sticky)
    assert repro.extra["regime_numbers"]["noise-free"]["slip"]["sticky"] == st
    row = next(r for r in repro.extra["regimes"] if r.claim.key == "open_loop_stickslip")
    assert row.cell("noise-free").computed == index_text(st)
    assert f"**{row.cell('noise-free').verdict}**: {index_text(st)}" in repro.report.read_text()


def test_noise_sweep_cells_are_the_simulators(repro):
    from nanofb.report._noise_section import NOISE_PLAN_QUICK, effective_noise, figure_verdicts
    from nanofb.sim import simulate
    from nanofb.sweep import with_value
    from nanofb.validate import STICK_SLIP_THRESHOLD, stick_slip

    noise = repro.extra["noise"]
    for name, cells in noise["cells"].items():
        assert [c["D_xi"] for c in cells] == list(getattr(NOISE_PLAN_QUICK, name))
        for c in cells:  # each flag follows from its index and floor by the criterion
            undecided = 3 * c["noise_floor"] >= STICK_SLIP_THRESHOLD
            assert c["flag"] == (-1 if undecided else int(c["index"] > STICK_SLIP_THRESHOLD))
    flags = {k: {float(d): f for d, f in v.items()} for k, v in noise["flags"].items()}
    verdicts = figure_verdicts(flags["smooth"], flags["sticky"])
    assert noise["verdicts"] == {str(k): v for k, v in verdicts.items()}
    eff = effective_noise({d: v for d, v in verdicts.items() if d > 0})
    assert noise["effective"] == eff
    if eff["below"] is not None and eff["above"] is not None:
        assert f"{eff['below']:.3g} nN^2 s" in noise["statement"]
        assert noise["statement"] in repro.report.read_text()
    # one cell against a direct simulation with the same settings (common seed)
    cell = noise["cells"]["sticky"][0]
    t_end, window = NOISE_PLAN_QUICK.size("sticky")
    d = with_value(PRESETS["paper-open-loop-stickslip"], "plant.D_xi", cell["D_xi"])
    res = simulate(d, controller="open-loop", n_paths=NOISE_PLAN_QUICK.n_paths, t_end=t_end, seed=3,
                   progress=False)
    assert cell["index"] == stick_slip(res, d, window=window).index


def test_estimator_prediction_against_measurement(repro):
    from nanofb.report._estimator_section import explained
    from nanofb.report._regimes import regime_design, regime_run_size
    from nanofb.validate import measure_paper_loop, paper_estimator_bias

    fb = PRESETS["paper-feedback"]
    est = repro.extra["estimator"]
    pred = paper_estimator_bias(fb)
    assert est["prediction"] == pred.to_dict()
    runner = _quick_runner()
    d = regime_design(fb, "noise-free")
    res = runner.run(d, "paper", **regime_run_size("noise-free", runner.settings, "feedback"))
    rows = [r for r in est["rows"] if r["run"] == "noise-free"]
    assert [r["window"] for r in rows] == [(2.0, 4.0), (4.0, 8.0), (16.0, 20.0)]
    for r in rows:
        m = measure_paper_loop(res, d, window=r["window"])
        assert r["measured_nm"] == m.mean_error_nm and r["predicted_nm"] == pred.mean_error(*r["window"])
        assert r["agrees"] == explained(r["measured_nm"], r["se_nm"], r["predicted_nm"], r["tolerance_nm"])
        # the mechanism predicts the deterministic simulation within its own bound, far from the DC-gain value
        assert abs(m.mean_error_nm - r["predicted_nm"]) <= pred.tolerance_nm
        assert m.lowest_root_fraction == 1.0
    assert abs(rows[0]["measured_nm"] - pred.bias_dc_only_nm) > pred.tolerance_nm
    slips = est["slips"]  # the first slip is the release; no slip exceeds the pinned-tip bound
    assert abs(slips["first_time_s"] - pred.release_time) <= 0.1
    assert slips["largest_nm"] <= pred.slip_big_nm
    assert "![paper estimator](paper_estimator.png)" in repro.report.read_text()


def test_conclusions_come_first_numbered_with_links(repro):
    text = repro.report.read_text()
    assert 1 <= len(repro.conclusions) <= 10
    body = text.split("## Conclusions", 1)[1]
    assert text.index("## Conclusions") < text.index("## The paper's numbers against nanofb's")
    for i, (sentence, anchor) in enumerate(repro.conclusions, 1):
        assert f"{i}. {sentence} [(section)](#{anchor})" in body
        assert f'<a id="{anchor}"></a>' in text, anchor


def test_reproduce_bad_design_file_exits_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nk_c = 1\n")
    out = str(tmp_path / "r")
    assert main(["reproduce", "--quick", "--design", str(bad), "--out", out, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("nanofb reproduce: error:")
    assert not (tmp_path / "r" / "report.md").exists()


def test_works_section_from_a_design_file(tmp_path):
    from nanofb import load_design
    from nanofb.design import spec_limits
    from nanofb.report._works_section import DEFAULT_DESIGN_FILE, works_section
    from nanofb.validate import Runner, RunSettings, validate_design

    runner = Runner(RunSettings(n_paths=3, t_end=1.0, seed=1, progress=False))
    figures = {}
    md, numbers = works_section(DEFAULT_DESIGN_FILE, runner, tmp_path, figures)
    design = load_design(DEFAULT_DESIGN_FILE)
    assert numbers["design"] == design.name and numbers["check"] == check_design(design).to_dict()
    assert numbers["estimator"] == design.controller.estimator
    val = validate_design(design, n_paths=3, seed=1, corners=False, progress=False)
    assert numbers["validate_all_passed"] == val.all_passed
    assert [c["name"] for c in numbers["validate"]] == [c.name for c in val.check.conditions]
    assert figures["works"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "](works.png)" in md
    assert len(numbers["runs"]) == 6  # design and paper's: its plant, the paper's noise under both laws
    lin = numbers["paper_noise_linear"]
    assert lin["friction"] == "linear" and lin["n_paths"] == 3
    assert isinstance(lin["validate_all_passed"], bool)
    limits = spec_limits(PRESETS["paper-feedback"])
    assert numbers["limits"] == limits.to_dict()
    assert all(f"- {line}" in md for line in limits.lines())
    none_md, none_numbers = works_section(None, runner, tmp_path, {})
    assert none_numbers["design"] is None and "No design file" in none_md
    assert none_numbers["limits"] == limits.to_dict()


def test_linear_friction_regime_and_what_works_at_the_papers_noise(repro):
    # issue 20: the paper's noise with friction linear about v*, decided per claim; the validated design there
    from dataclasses import replace

    from nanofb import load_design
    from nanofb.report._regimes import LINEAR_FRICTION, fd_temperature
    from nanofb.report._works_section import DEFAULT_DESIGN_FILE, LINEAR_VALIDATE_PATHS

    text = repro.report.read_text()
    fb = PRESETS["paper-feedback"]
    T = fd_temperature(fb.plant, fb.motion.v_star)
    assert f"{T:.4g} K" in text  # computed from k_B T = D_xi v*/(2 F_f1), not typed in
    numbers = repro.extra["regime_numbers"]
    assert numbers[LINEAR_FRICTION]["friction"] == "linear" and numbers["paper noise"]["friction"] == "smooth"
    for row in repro.extra["regimes"]:
        assert [c.friction for c in row.cells] == [numbers[c.regime]["friction"] for c in row.cells]
    assert f"{LINEAR_FRICTION} (`linear` friction)" in text and "paper noise (`smooth` friction)" in text
    works = repro.extra["works"]
    lin = works["paper_noise_linear"]
    design = load_design(DEFAULT_DESIGN_FILE)
    assert lin["friction"] == "linear" and lin["n_paths"] == min(LINEAR_VALIDATE_PATHS, 6)
    hot = replace(design.plant, D_xi=fb.plant.D_xi)
    assert lin["temperature_K"] == fd_temperature(hot, design.motion.v_star)
    assert lin["validate_all_passed"] == all(c["passed"] for c in lin["validate"])
    assert [c["name"] for c in lin["validate"]][0] == "no_divergence"
    # the paper's design in the linear column is the regime table's own run (the runner's cache)
    col = next(k for k in works["runs"] if "`linear` friction / paper's design" in k)
    assert works["runs"][col]["stick_slip_index"] == numbers[LINEAR_FRICTION]["slip"]["fb_paper"].index
