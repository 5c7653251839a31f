"""Design files: round trip, units, and every class of bad input."""

from pathlib import Path

import pytest

from nanofb import PRESETS, DesignError, design_to_toml, load_design, loads_design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
GOOD = (EXAMPLES / "paper-feedback.toml").read_text()


@pytest.mark.parametrize("path", sorted(p for p in EXAMPLES.glob("*.toml") if not p.stem.endswith("-design")),
                         ids=lambda p: p.stem)
def test_examples_match_presets(path):
    d = load_design(path)
    p = PRESETS[d.name]
    a, b = d.values(), p.values()
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == pytest.approx(b[k], rel=1e-12, abs=0), k


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*-design.toml")), ids=lambda p: p.stem)
def test_designed_examples_keep_the_presets_plant(path):
    """``nanofb design --validate`` output: the preset's plant, motion and initial state; its controller."""
    d = load_design(path)
    p = PRESETS[d.name]
    assert (d.plant, d.motion, d.initial, d.uncertainty) == (p.plant, p.motion, p.initial, p.uncertainty)
    assert d.controller.estimator in ("direct", "kalman") and d.spec is not None


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_round_trip_is_exact(name):
    d = PRESETS[name]
    assert loads_design(design_to_toml(d)) == d


def test_units_are_converted():
    text = GOOD.replace('k_c = "1 N/m"', 'k_c = "1000 mN/m"').replace(
        'm = "5e-11 kg"', 'm = "5e-8 g"'
    ).replace('T = "0.1 s"', 'T = "100 ms"').replace(
        'sqrt_D_xi = "0.1 nN*s**0.5"', 'D_xi = "1e-20 N**2*s"'
    )
    d = loads_design(text)
    assert d.plant.k_c == pytest.approx(1.0)
    assert d.plant.m == pytest.approx(5e-11)
    assert d.controller.T == pytest.approx(0.1)
    assert d.plant.D_xi == pytest.approx(0.01)


def _err(text: str) -> str:
    with pytest.raises(DesignError) as info:
        loads_design(text, "d.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("d.toml: ")
    return msg


def test_malformed_toml():
    assert "malformed TOML" in _err(GOOD + "\n[plant\n")


def test_unknown_key_and_section():
    assert "plant.k_cc: unknown key" in _err(GOOD.replace("k_c =", "k_cc ="))
    assert "plantt: unknown section" in _err(GOOD + '\n[plantt]\nx = "1 nm"\n')


def test_missing_key_and_section():
    assert "plant.a: missing key" in _err(GOOD.replace('a = "0.25 nm"\n', ""))
    assert "plant.D_xi: missing key (or sqrt_D_xi or temperature)" in _err(
        GOOD.replace('sqrt_D_xi = "0.1 nN*s**0.5"\n', "")
    )
    text = GOOD.split("[controller]")[0]
    assert "controller: missing section" in _err(text)


def test_wrong_dimension():
    msg = _err(GOOD.replace('a = "0.25 nm"', 'a = "0.25 nN"'))
    assert "plant.a: wrong dimension" in msg


def test_unparseable_and_bare_number():
    assert "plant.a: cannot parse" in _err(GOOD.replace('a = "0.25 nm"', 'a = "0.25 nm nm)"'))
    assert "plant.a: a bare number needs units" in _err(GOOD.replace('a = "0.25 nm"', "a = 0.25"))


def test_non_finite_and_out_of_range():
    assert "plant.a: must be finite" in _err(GOOD.replace('a = "0.25 nm"', 'a = "inf nm"'))
    assert "plant.a: must be finite" in _err(GOOD.replace('a = "0.25 nm"', 'a = "nan nm"'))
    assert "plant.m: must be > 0" in _err(GOOD.replace('m = "5e-11 kg"', 'm = "-5e-11 kg"'))
    assert "controller.k_I: must be >= 0" in _err(
        GOOD.replace('k_I = "1 N/(m*s)"', 'k_I = "-1 N/(m*s)"')
    )


def test_both_sqrt_and_plain():
    both = 'sqrt_D_xi = "0.1 nN*s**0.5"\nD_xi = "0.01 nN**2*s"'
    msg = _err(GOOD.replace('sqrt_D_xi = "0.1 nN*s**0.5"', both))
    assert "either sqrt_D_xi or D_xi" in msg


def test_missing_file(tmp_path):
    with pytest.raises(DesignError, match="cannot read"):
        load_design(tmp_path / "nope.toml")


def test_sample_period_key():
    text = GOOD.replace('T = "0.1 s"', 'T = "0.1 s"\nTs = "100 us"')
    d = loads_design(text)
    assert d.controller.Ts == pytest.approx(1e-4) and d.controller.sample_period == pytest.approx(1e-4)
    assert loads_design(design_to_toml(d)) == d
    assert loads_design(GOOD).controller.sample_period == pytest.approx(0.1 / 100)
    with pytest.raises(DesignError, match=r"controller\.Ts.*integer multiple"):
        loads_design(GOOD.replace('T = "0.1 s"', 'T = "0.1 s"\nTs = "0.3 ms"'))
    with pytest.raises(DesignError, match=r"controller\.Ts.*> 0"):
        loads_design(GOOD.replace('T = "0.1 s"', 'T = "0.1 s"\nTs = "-1 ms"'))


def test_with_gains_keeps_samples_per_window():
    d = PRESETS["weak-noise-fast"]
    n = d.controller.T / d.controller.Ts
    for T in (1e-6, 0.037, 3.0):
        c = d.with_gains(T=T).controller
        assert c.T == T and c.T / c.Ts == pytest.approx(n, rel=1e-12)
    assert d.with_gains(T=0.2, Ts=1e-3).controller.Ts == 1e-3
    assert PRESETS["paper-feedback"].with_gains(T=0.3).controller.sample_period == pytest.approx(0.003)
    with pytest.raises(DesignError, match=r"controller\.Ts"):
        d.with_gains(Ts=3e-7)  # 0.1 / 3e-7 is not an integer, even for a large ratio
