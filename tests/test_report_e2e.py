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
    for heading in ("## Conclusions", "## The paper's numbers against nanofb's", "## Open loop",
                    "## Feedback vs open loop", "## `nanofb check` of the paper's designs",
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
