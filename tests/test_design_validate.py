"""``nanofb design --validate`` and the linear ``nanofb design``: outputs that check and validate pass."""

import json
from pathlib import Path

import pytest

from nanofb import PRESETS, load_design
from nanofb._params import integer_ratio
from nanofb.cli import main
from nanofb.design import design_validate
from nanofb.validate import validate_design

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quiet_search():
    return design_validate(PRESETS["weak-noise-quiet"], progress=False)


def test_weak_noise_quiet_is_validated_with_a_causal_estimator(quiet_search):
    s = quiet_search
    assert s.validated and s.validation.all_passed and s.limits.feasible
    c = s.design.controller
    assert c.estimator in ("direct", "kalman") and c.Ts >= s.design.spec.Ts_min
    assert integer_ratio(c.T, c.Ts) is not None and integer_ratio(s.validation.t_end, c.Ts) is not None
    doc = json.loads(s.to_json())
    assert doc["validated"] and doc["validation"]["all_passed"]


def test_validate_repeats_the_final_validation(quiet_search):
    """The design's own validation is exactly what ``validate_design`` (defaults) gives again."""
    again = validate_design(quiet_search.design, progress=False)
    first = quiet_search.validation.check.conditions
    assert [c.lhs for c in again.check.conditions] == [c.lhs for c in first]


def test_the_committed_example_passes_check_and_validate(capsys):
    path = str(ROOT / "examples" / "weak-noise-quiet-design.toml")
    assert main(["check", path]) == 0
    assert main(["validate", path, "--no-progress", "--paths", "8", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "corner" not in out  # no uncertainty: nothing about corners
    head = Path(path).read_text(encoding="utf-8").splitlines()[0]
    assert head == "# nanofb design --validate: VALIDATED"


def test_infeasible_design_exits_1_marked_not_validated(tmp_path, capsys):
    out = tmp_path / "pf.toml"
    code = main(["design", "preset:paper-feedback", "--validate", "-o", str(out), "--json", "--no-progress"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and not doc["validated"]
    assert {lim["limited_by"] for lim in doc["limits"]["limits"]} == {"D_xi"}
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# nanofb design --validate: NOT validated") and "needed D_xi <=" in text
    load_design(out)


def test_linear_design_reports_box_edges_with_units_and_writes_a_round_Ts(tmp_path, capsys):
    out = tmp_path / "d.toml"
    main(["design", "preset:paper-uncertain", "-o", str(out)])
    text = capsys.readouterr().out
    assert "upper bound of the search box" in text and "N/m" in text
    fast = tmp_path / "f.toml"
    main(["design", "preset:weak-noise-fast", "--vary", "k_x,k_I,T,gamma_ft", "-o", str(fast)])
    c = load_design(fast).controller
    assert integer_ratio(c.T, c.Ts) is not None
    assert integer_ratio(2.0, c.Ts) is not None and integer_ratio(0.5, c.Ts) is not None  # round durations
