"""Packaging: dependencies, version, package data, ``nanofb example`` and the first-run note."""

from __future__ import annotations

import tomllib
from importlib.metadata import version
from pathlib import Path
from types import SimpleNamespace

import pytest

import nanofb
from nanofb import PRESETS, load_design, loads_design
from nanofb._params import square_of_decimal
from nanofb._presets import FILE_UNITS, example_toml
from nanofb.cli import main
from nanofb.sim._first_run import compile_note, needs_compiling

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_dependencies_are_the_ones_used():
    deps = PYPROJECT["project"]["dependencies"]
    names = {d.split(">")[0].split("=")[0].split("[")[0].strip() for d in deps}
    assert "numpy>=2.0" in [d.split("#")[0].strip() for d in deps]  # np.trapezoid
    assert "h5netcdf" not in names and "ipywidgets" not in names
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert any(d.startswith("ipywidgets") for d in extras["notebook"])
    assert any(d.startswith("ipywidgets") for d in extras["dev"])


def test_package_data_globs_match_files():
    for pattern in PYPROJECT["tool"]["setuptools"]["package-data"]["nanofb"]:
        assert list((ROOT / "nanofb").glob(pattern)), f"package-data glob {pattern!r} matches nothing"


def test_version_comes_from_the_installed_metadata():
    assert nanofb.__version__ == version("nanofb")
    assert version("nanofb") == PYPROJECT["project"]["version"]


@pytest.mark.parametrize("name", list(PRESETS))
def test_example_files_are_the_presets(name):
    path = ROOT / "examples" / f"{name}.toml"
    assert path.read_text(encoding="utf-8") == example_toml(PRESETS[name]), (
        f"examples/{name}.toml is stale: nanofb example {name} -o examples/{name}.toml --force")
    assert load_design(path) == PRESETS[name]
    assert loads_design(example_toml(PRESETS[name])) == PRESETS[name]


def test_file_units_convert_exactly():
    # the example writer relies on pint converting each file unit to the internal one exactly
    from nanofb import _schema
    from nanofb._design_file import parse_quantity

    for key, unit in FILE_UNITS.items():
        found = _schema.alias(key)  # an alias (sqrt_D_xi, temperature, ...) has its own internal unit
        internal = found[1].unit if found is not None else _schema.key(key).unit
        for value in (1.0, 0.1, 5e-11, 3.7, 1e13, 2e-11):
            assert parse_quantity(f"{value!r} {unit}", internal, key) == value, (key, value)


def test_sqrt_noise_squares_the_decimal_as_written():
    assert 0.1 * 0.1 != 0.01 and square_of_decimal(0.1) == 0.01
    assert square_of_decimal(3.0) == 9.0
    d = loads_design(example_toml(PRESETS["paper-feedback"]).replace('sqrt_D_xi = "0.1', 'sqrt_D_xi = "0.7'))
    assert d.plant.D_xi == 0.49 and 0.7 * 0.7 != 0.49


def test_example_command_writes_a_checkable_file(tmp_path, capsys):
    out = tmp_path / "mine.toml"
    assert main(["example", "paper-uncertain", "-o", str(out)]) == 0
    assert load_design(out) == PRESETS["paper-uncertain"]
    assert main(["example", "paper-uncertain", "-o", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["example", "weak-noise", "-o", str(out), "--force"]) == 0
    assert load_design(out) == PRESETS["weak-noise"]
    assert main(["example", "weak-noise", "-o", str(tmp_path)]) == 2
    assert main(["example", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "unknown preset 'nope'" in err[-1]
    assert main(["example"]) == 0
    listing = capsys.readouterr().out
    assert all(n in listing for n in PRESETS)
    assert main(["example", "paper-feedback"]) == 0
    assert loads_design(capsys.readouterr().out) == PRESETS["paper-feedback"]


def test_first_run_note_only_when_a_kernel_must_compile(tmp_path):
    cached = tmp_path / "k.nbi"
    index = SimpleNamespace(_cache_file=SimpleNamespace(_index_path=str(cached)))
    fake = SimpleNamespace(signatures=[], _cache=index)
    assert needs_compiling(fake) and "compiling the simulator kernels" in compile_note((fake,))
    cached.write_text("")
    assert not needs_compiling(fake) and compile_note((fake,)) is None
    loaded = SimpleNamespace(signatures=["(float64,)"])
    assert not needs_compiling(loaded)
    assert not needs_compiling(object())  # not a numba dispatcher: say nothing
