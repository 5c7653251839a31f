"""The schema of the design keys (``nanofb/_schema.py``): every table of keys is a view of it.

Checked against independent facts: pint's conversion of each file unit, the dataclass fields
(the keys' physics), the sympy assumptions of the symbols, the README; and end to end, a key
added to the schema (with its dataclass field) in a copy of the package appears in parsing, the
range check, the writer, the command-line help and the README table.
"""

import dataclasses
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pint
import pytest

import nanofb._schema as schema
from nanofb._design_file import ACCEPTED_KEYS, CHOICE_KEYS, design_to_toml, loads_design
from nanofb._dev.readme import BEGIN, END, readme_table_block, with_table
from nanofb._inputs import GAIN_AXES
from nanofb._params import (
    DESIGN_ESTIMATORS,
    STICK_SLIP_CHOICES,
    UNITS,
    ControllerParams,
    DesignError,
    Initial,
    Motion,
    Plant,
    Spec,
    Uncertainty,
)
from nanofb._presets import FILE_UNITS, PRESETS, example_toml
from nanofb._ranges import RANGES
from nanofb.analysis import SAMPLED_AXES
from nanofb.sweep import SWEEP_KEYS
from nanofb.symbolic import GAIN_KEYS, SYMBOLS

ROOT = Path(__file__).resolve().parents[1]
UREG = pint.UnitRegistry()
CLASSES = {"plant": Plant, "motion": Motion, "controller": ControllerParams, "uncertainty": Uncertainty,
           "initial": Initial, "spec": Spec}
FEEDBACK = PRESETS["paper-feedback"]


# ------------------------------------------------------------------ the entries
def test_every_dataclass_field_is_one_schema_key_and_back():
    # an alias the dataclass also keeps as given (plant.temperature, for the round trip) is a field
    kept = {a.name for k in schema.KEYS for a in k.aliases}
    for sec, cls in CLASSES.items():
        names = [f.name for f in dataclasses.fields(cls) if f.name not in kept]
        assert [k.name for k in schema.keys_of(sec)] == names, sec


@pytest.mark.parametrize("name", sorted(schema.FILE_UNITS))
def test_file_unit_is_the_internal_number_by_pint(name):
    """Writing the internal number in the file unit is exact: pint's factor is 1 (to 1e-15)."""
    found = schema.alias(name)
    internal = found[1].unit if found else schema.key(name).unit
    factor = UREG.Quantity(1.0, schema.FILE_UNITS[name]).to(internal).magnitude
    assert factor == pytest.approx(1.0, rel=1e-15)


def test_one_spelling_of_each_unit():
    units = set(schema.FILE_UNITS.values())
    assert "N/(m*s)" in units and "N/(m s)" not in units and "nN^2 s" not in units
    assert schema.FILE_UNITS["k_x"] == "N/m" and schema.FILE_UNITS["D_xi"] == "nN**2*s"
    assert schema.FILE_UNITS["sqrt_D_xi"] == "nN*s**0.5"


def test_sign_rules_are_the_symbols_assumptions():
    for name, sym in SYMBOLS.items():
        if name not in schema.UNITS or schema.key(name).section == "uncertainty":
            continue  # the phases theta, theta_p; offsets are real
        rule = schema.key(name).sign
        want = {"positive": (True, True), "nonnegative": (None, True), "any": (None, None)}[rule]
        assert (sym.is_positive, sym.is_nonnegative) == want, name


# ------------------------------------------------------------------ the derived tables
def test_tables_are_views_of_the_schema():
    quantities = [k for k in schema.KEYS if k.kind == "quantity"]
    assert UNITS == {k.name: k.unit for k in quantities}
    assert RANGES == {k.name: k.range for k in quantities if k.range is not None}
    assert FILE_UNITS == schema.FILE_UNITS
    assert ACCEPTED_KEYS["plant"]["sqrt_D_xi"] == "nN*s**0.5"
    assert ACCEPTED_KEYS["controller"]["estimator"] == "choice"
    assert CHOICE_KEYS[("controller", "estimator")] == DESIGN_ESTIMATORS == ("paper", "direct", "kalman")
    assert CHOICE_KEYS[("spec", "stick_slip")] == STICK_SLIP_CHOICES
    assert CHOICE_KEYS[("spec", "robust")] == "bool"
    assert GAIN_KEYS == ("k_x", "k_I", "T", "gamma_ft", "Ts")
    gains = {"k_x": "N/m", "k_I": "N/(m*s)", "T": "s", "gamma_ft": "1/s"}
    assert {n: a.unit for n, a in GAIN_AXES.items()} == gains
    assert GAIN_AXES["T"].positive and not GAIN_AXES["k_x"].positive
    assert SAMPLED_AXES == {**gains, "Ts": "s"}
    assert "plant.sqrt_D_eta" in SWEEP_KEYS and "controller.estimator" not in SWEEP_KEYS
    names = {f"{k.section}.{n}" for k in quantities for n in (k.name, *(a.name for a in k.aliases))}
    assert set(SWEEP_KEYS) == names


@pytest.mark.parametrize("k", [k for k in schema.KEYS if k.kind == "quantity" and k.sign != "any"],
                         ids=lambda k: k.path)
def test_sign_rule_is_enforced(k):
    """Zero is refused by ``positive`` and accepted by ``nonnegative``; a negative value by both."""
    cls = CLASSES[k.section]
    base = {"plant": FEEDBACK.plant, "motion": FEEDBACK.motion, "controller": FEEDBACK.controller,
            "initial": Initial(), "spec": Spec()}[k.section]
    estimator = {"lowpass_tau": "direct", "kalman_disturbance": "kalman"}.get(k.name)
    if estimator:  # options of one estimator only
        base = dataclasses.replace(base, estimator=estimator)
    assert isinstance(base, cls)
    with pytest.raises(DesignError, match=rf"{k.section}\.{k.name}: must be"):
        dataclasses.replace(base, **{k.name: -1.0})
    if k.sign == "positive":
        with pytest.raises(DesignError, match=r"must be > 0"):
            dataclasses.replace(base, **{k.name: 0.0})
    else:
        assert getattr(dataclasses.replace(base, **{k.name: 0.0}), k.name) == 0.0


def test_aliases_are_exclusive_and_square_the_decimal():
    text = example_toml(FEEDBACK)
    assert 'sqrt_D_xi = "0.1 nN*s**0.5"' in text and loads_design(text).plant.D_xi == 0.01
    both = text.replace('sqrt_D_xi = "0.1 nN*s**0.5"', 'sqrt_D_xi = "0.1 nN*s**0.5"\nD_xi = "0.01 nN**2*s"')
    with pytest.raises(DesignError, match="give either sqrt_D_xi or D_xi, not both"):
        loads_design(both)
    with pytest.raises(DesignError, match=r"plant\.D_xi: missing key \(or sqrt_D_xi or temperature\)"):
        loads_design(text.replace('sqrt_D_xi = "0.1 nN*s**0.5"\n', ""))
    with pytest.raises(DesignError, match=r"plant\.sqrt_D_xi: must be >= 0"):
        loads_design(text.replace('sqrt_D_xi = "0.1', 'sqrt_D_xi = "-0.1'))


def test_an_alias_may_read_the_other_keys(monkeypatch):
    """An alias's conversion sees every quantity of the file, later sections included (as a
    temperature would need ``F_f1`` and ``v_star``), and excludes the key and its other aliases."""
    def to_base(value, context):
        return value * context["F_f1"] / context["v_star"]

    d_xi = schema.key("D_xi")
    probe = schema.Alias("probe", "nN", "nN", "force", "test alias", to_base, needs=("F_f1", "v_star"))
    k = dataclasses.replace(d_xi, aliases=(*d_xi.aliases, probe))
    monkeypatch.setitem(schema._ALIASES, "probe", (k, probe))
    monkeypatch.setitem(ACCEPTED_KEYS["plant"], "probe", "nN")
    text = example_toml(FEEDBACK)  # F_f1 = 1 nN, v_star = 3 nm/s
    assert loads_design(text.replace('sqrt_D_xi = "0.1 nN*s**0.5"', 'probe = "6 nN"')).plant.D_xi == 2.0
    with pytest.raises(DesignError, match="give either probe or sqrt_D_xi, not both"):
        loads_design(text.replace('a = "0.25 nm"', 'a = "0.25 nm"\nprobe = "1 nN"'))
    needy = dataclasses.replace(probe, needs=("F_f1", "Da"))  # the file has no [uncertainty]
    monkeypatch.setitem(schema._ALIASES, "probe", (k, needy))
    with pytest.raises(DesignError, match=r"plant\.probe: needs Da in the file"):
        loads_design(text.replace('sqrt_D_xi = "0.1 nN*s**0.5"', 'probe = "6 nN"'))
    table = schema.readme_table(tuple(k if e is d_xi else e for e in schema.KEYS))
    assert "`D_xi` / `sqrt_D_xi` / `temperature` / `probe`" in table


def test_malformed_entries_are_refused():
    with pytest.raises(ValueError, match="section"):
        schema.Key("plants", "x", "m", "nm", "nm", "length")
    with pytest.raises(ValueError, match="quantity needs"):
        schema.Key("plant", "x", "m")
    with pytest.raises(ValueError, match="choices"):
        schema.Key("plant", "x", "m", kind="choice")
    with pytest.raises(ValueError, match="range"):
        schema.Key("plant", "x", "m", "nm", "nm", "length", (2.0, 1.0))
    with pytest.raises(ValueError, match="span"):
        schema.Key("controller", "x", "m", "s", "s", "time", axes=frozenset({"region"}))
    with pytest.raises(ValueError, match="unique"):
        schema._check_keys((*schema.KEYS, schema.Key("spec", "k_c", "again", "nN/nm", "N/m", "stiffness")))


def test_dphi_is_bounded_by_a_full_turn():
    assert schema.RANGES["Dphi"] == (0.0, 2 * math.pi) and "Dphi" in schema.SIGNED


# ------------------------------------------------------------------ the README
def test_readme_table_is_the_generated_one():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert readme_table_block(text) == schema.readme_table(), (
        "README.md's design-key table is stale: python -m nanofb._dev readme-table --write")
    assert with_table(text) == text


def test_readme_table_rows():
    rows = schema.readme_table().splitlines()
    assert len(rows) == 2 + len(schema.KEYS)
    k_i = next(r for r in rows if "| `k_I` |" in r)
    assert "`N/(m*s)`" in k_i and "0 to 1e20" in k_i and "(gain)" in k_i
    assert any("`D_xi` / `sqrt_D_xi`" in r and "`nN**2*s` / `nN*s**0.5`" in r for r in rows)
    assert any("`F_f0`" in r and "abs <= 1e6" in r for r in rows)
    with pytest.raises(ValueError, match="pair"):
        with_table(f"{END}\n{BEGIN}")


# ------------------------------------------------------------------ one entry is enough
_NEW_KEY = '''
KEYS = (*KEYS, Key("controller", "latency_probe", "test key: a loop latency", "s", "s", "time",
                   (1e-9, 1.0), "nonnegative", default="none"),
        Key("plant", "law_probe", "test key: a friction law", kind="choice", choices=("smooth", "paper")))
_check_keys(KEYS)
'''

_PROBE = r'''
import contextlib, io, sys
import nanofb
from nanofb._design_file import design_to_toml, loads_design
from nanofb._dev.readme import with_table
from nanofb._params import DesignError
from nanofb._presets import PRESETS, example_toml
from nanofb._ranges import RANGES
from nanofb.cli import main
from nanofb.sweep import SWEEP_KEYS
assert nanofb.__file__.startswith(sys.argv[1]), nanofb.__file__
text = example_toml(PRESETS["paper-feedback"]).replace("[uncertainty]", "")
text = text.replace('gamma_ft = "1 1/s"', 'gamma_ft = "1 1/s"\nlatency_probe = "2 ms"')
d = loads_design(text)
print("parsed", d.controller.latency_probe)
print("range", RANGES["latency_probe"])
for bad in ("2 s", "-1 ms"):
    try:
        loads_design(text.replace('"2 ms"', f'"{bad}"'))
    except DesignError as exc:
        print("refused", exc)
print("written", [line for line in design_to_toml(d).splitlines() if "latency" in line])
print("sweep", SWEEP_KEYS["controller.latency_probe"])
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
    main(["sweep", "--help"])
print("help", "controller.latency_probe [s]" in " ".join(out.getvalue().split()))
readme = open(sys.argv[2], encoding="utf-8").read()
print("readme", [r for r in with_table(readme).splitlines() if "latency_probe" in r])
from dataclasses import replace
law = replace(d, plant=replace(d.plant, law_probe="paper"))
print("example", [line for line in example_toml(law).splitlines() if "law_probe" in line])
written = design_to_toml(law).count('law_probe = "paper"')
print("choice", loads_design(example_toml(law)).plant.law_probe, written)
try:
    loads_design(example_toml(law).replace('"paper"', '"bogus"'))
except DesignError as exc:
    print("refused", exc)
print("default", [line for line in example_toml(d).splitlines() if "law_probe" in line])
'''


def test_a_key_added_in_one_place_appears_everywhere(tmp_path):
    """One schema entry plus its dataclass field (its physics), nothing else: the key is parsed,
    range- and sign-checked, written, listed by ``nanofb sweep --help`` and in the README table."""
    pkg = tmp_path / "nanofb"
    shutil.copytree(ROOT / "nanofb", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    src = (pkg / "_schema.py").read_text(encoding="utf-8")
    anchor = "_check_keys(KEYS)\n"
    assert src.count(anchor) == 1
    (pkg / "_schema.py").write_text(src.replace(anchor, anchor + _NEW_KEY), encoding="utf-8")
    params = (pkg / "_params.py").read_text(encoding="utf-8")
    field = "    kalman_disturbance: float | None = None\n"
    assert params.count(field) == 1
    params = params.replace(field, field + "    latency_probe: float | None = None\n")
    noise = "    D_eta: float\n"
    assert params.count(noise) == 1
    (pkg / "_params.py").write_text(params.replace(noise, noise + '    law_probe: str = "smooth"\n'),
                                    encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NANOFB_NO_CACHE": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    run = subprocess.run([sys.executable, "-c", _PROBE, str(pkg), str(ROOT / "README.md")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr
    out = run.stdout
    assert "parsed 0.002\n" in out and "range (1e-09, 1.0)\n" in out
    assert "controller.latency_probe: 2 s is outside the plausible range latency_probe in [1e-09, 1] s" in out
    assert "controller.latency_probe: must be >= 0" in out
    assert "written ['latency_probe = \"0.002 s\"']" in out and "sweep s\n" in out and "help True\n" in out
    row = "| `controller` | `latency_probe` | `s` | none | test key: a loop latency | 1e-9 to 1 |"
    assert f"readme [{row!r}]" in out
    assert "example ['law_probe = \"paper\"']" in out and "choice paper 1\n" in out and "default []\n" in out
    assert "plant.law_probe: expected one of 'smooth', 'paper', got 'bogus'" in out
    # and in this package, without the entry, none of it
    assert "latency_probe" not in RANGES and "controller.latency_probe" not in SWEEP_KEYS
    with pytest.raises(DesignError, match="unknown key"):
        loads_design(example_toml(FEEDBACK).replace('gamma_ft = "1 1/s"', 'latency_probe = "2 ms"'))
    assert "latency_probe" not in design_to_toml(FEEDBACK)
