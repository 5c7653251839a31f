"""'save design' writes a file that `nanofb check` accepts and reads back to the same design."""

import json

import pytest

from nanofb import PRESETS, DesignError, load_design
from nanofb.cli import main
from nanofb.tuning import save_design, tuning_state


@pytest.mark.parametrize("name", ["paper-uncertain", "weak-noise"])
def test_saved_file_round_trips_and_nanofb_check_accepts_it(tmp_path, capsys, name):
    d = tuning_state(name, k_x=17.5, k_I=0.123456789, T=0.0375, gamma_ft=0.8)
    saved = save_design(d, tmp_path / "tuned.toml")
    assert saved.path.read_text().startswith("# written by the nanofb gain tuner")
    assert load_design(saved.path) == d == saved.design
    code = main(["check", str(saved.path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == (0 if saved.check.all_passed else 1)
    assert out["all_passed"] == saved.check.all_passed
    assert out["design"] == d.name
    by_name = {c["name"]: c for c in out["conditions"]}
    for c in saved.check.conditions:
        assert by_name[c.name]["passed"] == c.passed
    assert f"exits {code}" in saved.message


def test_unusable_paths_are_one_line_design_errors(tmp_path):
    d = PRESETS["paper-feedback"]
    cases = [
        (tmp_path / "design.txt", "must end in .toml"),
        (tmp_path / "missing" / "d.toml", "does not exist"),
    ]
    (tmp_path / "dir.toml").mkdir()
    cases.append((tmp_path / "dir.toml", "is a directory"))
    for path, problem in cases:
        with pytest.raises(DesignError, match=problem) as info:
            save_design(d, path)
        assert "\n" not in str(info.value) and str(path) in str(info.value)
    existing = tmp_path / "e.toml"
    save_design(d, existing)
    with pytest.raises(DesignError, match="exists"):
        save_design(d, existing, overwrite=False)
    with pytest.raises(TypeError):
        save_design("paper-feedback", existing)
