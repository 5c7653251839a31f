"""``[plant] temperature``: D_xi by fluctuation-dissipation, D_xi = 2 k_B T F_f1/v* (friction linear
about v*), against the closed form in SI; bad input; round trips through the writers and a run's
provenance."""

from __future__ import annotations

from dataclasses import replace

import pytest

from nanofb import PRESETS, loads_design
from nanofb._design_file import design_to_toml
from nanofb._params import DesignError, Motion
from nanofb._presets import example_toml
from nanofb.cli import main
from nanofb.sim import simulate

K_B_SI = 1.380649e-23  # J/K, exact (SI 2019)
PAPER = PRESETS["paper-feedback"]


def _toml(extra: str, *, drop_D_xi: bool = True) -> str:
    text = design_to_toml(PAPER)
    lines = [ln for ln in text.splitlines() if not (drop_D_xi and ln.startswith("D_xi"))]
    i = lines.index("[plant]")
    return "\n".join(lines[:i + 1] + extra.splitlines() + lines[i + 1:]) + "\n"


def test_300_K_on_the_paper_tip_is_the_closed_form():
    d = loads_design(_toml('temperature = "300 K"\nfriction = "linear"'))
    F_f1, v_star = PAPER.plant.F_f1 * 1e-9, PAPER.motion.v_star * 1e-9  # N, m/s
    D_si = 2 * K_B_SI * 300.0 * F_f1 / v_star  # N**2 s
    assert d.plant.D_xi * 1e-18 == pytest.approx(D_si, rel=1e-12)
    assert d.plant.D_xi == pytest.approx(2.8e-3, abs=0.05e-3)  # the 2.8e-3 nN**2 s
    hot = loads_design(_toml('temperature = "1000 K"\nfriction = "linear"'))
    assert hot.plant.D_xi == pytest.approx(PAPER.plant.D_xi, rel=0.1)  # the paper's 0.01: about 1000 K
    # a design whose v* (or D_xi) changed keeps its D_xi and drops the temperature it no longer has
    moved = replace(d, motion=Motion(6.0))
    assert moved.plant.D_xi == d.plant.D_xi and moved.plant.temperature is None
    assert replace(d, plant=replace(d.plant, D_xi=0.0)).plant.temperature is None


def test_round_trips_through_the_writers_and_the_run_provenance():
    d = loads_design(_toml('temperature = "300 K"\nfriction = "linear"'))
    for text in (design_to_toml(d), example_toml(d)):
        assert 'temperature = "300' in text and "D_xi" not in text
        assert loads_design(text) == d
    res = simulate(d, t_end=0.002, n_paths=1, progress=False)
    back = loads_design(res.ds.attrs["design_toml"])
    assert back == d and back.plant.temperature == 300.0


@pytest.mark.parametrize("extra, drop, words", [
    ('temperature = "300 K"\nfriction = "linear"', False, "not both"),
    ('temperature = "300 K"', True, 'needs friction = "linear"'),
    ('temperature = "300 K"\nfriction = "paper"', True, 'needs friction = "linear"'),
    ('temperature = "-5 K"\nfriction = "linear"', True, "plant.temperature"),
    ('temperature = "300 m"\nfriction = "linear"', True, "plant.temperature"),
])
def test_bad_temperature_is_one_line_and_exit_2(tmp_path, capsys, extra, drop, words):
    bad = tmp_path / "bad.toml"
    bad.write_text(_toml(extra, drop_D_xi=drop), encoding="utf-8")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err
    with pytest.raises(DesignError, match="plant.temperature"):
        replace(PAPER.plant, temperature=300.0)  # smooth friction: refused in the API as well


def test_check_says_what_the_temperature_gave(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text(_toml('temperature = "300 K"\nfriction = "linear"'), encoding="utf-8")
    main(["check", str(f)])
    out = capsys.readouterr().out
    assert "temperature = 300 K gives D_xi = 2 k_B T F_f1/v* = 0.002761 nN**2*s" in out
    assert "equivalent temperature" in out


def test_the_thermal_noise_follows_the_true_friction_at_each_corner():
    from nanofb._params import Uncertainty
    from nanofb.validate import box_corners

    d = loads_design(_toml('temperature = "300 K"\nfriction = "linear"'))
    d = replace(d, uncertainty=Uncertainty(DF_f1=0.1, Dk_c=0.05))
    for c in box_corners(d):
        F_f1 = (PAPER.plant.F_f1 + c.uncertainty.DF_f1) * 1e-9  # N
        D_si = 2 * K_B_SI * 300.0 * F_f1 / (PAPER.motion.v_star * 1e-9)
        assert c.true_plant().D_xi * 1e-18 == pytest.approx(D_si, rel=1e-12)
    # a D_xi given as a number is what every corner simulates
    plain = replace(PAPER, uncertainty=Uncertainty(DF_f1=0.1))
    assert {c.true_plant().D_xi for c in box_corners(plain)} == {PAPER.plant.D_xi}
