"""Sweep axes in the design-file units (issue 21): labels, JSON, netCDF ``units``, one spelling each.

The internal units (nm, nN, s, kg) and the design-file units (``nanofb._schema.FILE_UNITS``: N/m for
``k_x``, N/(m*s) for ``k_I``) carry the same number, so an axis shows the file unit with no
conversion; pint checks that the number is the same (rel 1e-12). The CLI test sweeps only invalid
designs (``k_x < 0``): every cell fails for its design reason and nothing is simulated (< 3 s).
"""

import json
import re

import pint
import pytest
import xarray as xr

from nanofb import _schema
from nanofb.cli import main
from nanofb.sweep import SWEEP_KEYS, SweepAxis, SweepResult
from nanofb.sweep._axes import cf_units

UREG = pint.UnitRegistry()

#: UDUNITS-2 syntax of the design-file units: symbols with an optional prefix, integer powers,
#: products and quotients, parentheses (UDUNITS-2 grammar; checked against cf-units 3.3.1 by hand).
_FACTOR = r"(?:n|k|m|u)?(?:m|N|s|g|kg|K|rad|Hz)(?:\*\*-?\d+)?|1"
_UDUNITS = re.compile(rf"(?:{_FACTOR}|\((?:{_FACTOR})(?:[*/](?:{_FACTOR}))*\))"
                      rf"(?:[*/](?:{_FACTOR}|\((?:{_FACTOR})(?:[*/](?:{_FACTOR}))*\)))*")


@pytest.mark.parametrize("key", sorted(SWEEP_KEYS))
def test_every_axis_shows_its_design_file_unit_with_the_same_number(key):
    axis = SweepAxis(key, (1.0,))
    name = key.split(".", 1)[1]
    assert axis.unit == _schema.FILE_UNITS[name] and axis.internal_unit == SWEEP_KEYS[key]
    if axis.unit != "1":
        assert UREG.Quantity(1.0, axis.unit).to(axis.internal_unit).magnitude == pytest.approx(1.0, rel=1e-12)
    assert axis.to_dict()["unit"] == axis.unit
    cf = cf_units(axis.unit)
    if "**0.5" in axis.unit or axis.unit == "dB":  # a noise amplitude, a decibel: not in UDUNITS-2
        assert cf is None
    elif axis.unit == "deg":
        assert cf == "degree"  # UDUNITS-2's spelling of the plane angle
    else:
        assert cf == axis.unit and _UDUNITS.fullmatch(cf), cf


def test_cli_labels_json_and_netcdf_in_file_units(tmp_path, capsys):
    out, png = tmp_path / "s.nc", tmp_path / "s.png"
    rc = main(["sweep", "preset:weak-noise", "--x", "controller.k_x:-2:-1:2", "--y",
               "plant.force_noise_asd:1e-3:2e-3:2", "--paths", "3", "--t-end", "0.01", "--no-progress",
               "-o", str(out), "--plot", str(png), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert [(a["key"], a["unit"]) for a in doc["axes"]] == [("controller.k_x", "N/m"),
                                                            ("plant.force_noise_asd", "nN/Hz**0.5")]
    assert doc["cells_failed"] == 4 and all("got -2 N/m" in f or "got -1 N/m" in f for f in doc["failures"])
    with xr.open_dataset(out) as ds:
        kx, asd = ds["controller.k_x"].attrs, ds["plant.force_noise_asd"].attrs
        assert kx["units"] == kx["design_file_unit"] == "N/m"
        assert "units" not in asd and asd["design_file_unit"] == "nN/Hz**0.5" and "UDUNITS" in asd["comment"]
    res = SweepResult.from_netcdf(out)
    h = res.plot("sigma_x", boundary=False)
    assert h.ax.get_xlabel() == "controller.k_x [N/m]"
    assert h.ax.get_ylabel() == "plant.force_noise_asd [nN/Hz**0.5]"
    assert h.colorbar.ax.get_ylabel() == "sigma_x [nm]"
    __import__("matplotlib.pyplot").pyplot.close(h.figure)


def test_messages_write_the_design_file_unit():
    from nanofb import PRESETS, DesignError
    from nanofb.sweep import parse_axis

    with pytest.raises(DesignError, match=r"\(e\.g\. N/m\)"):
        parse_axis("controller.k_x:1 s:2 s:3")
    with pytest.raises(DesignError, match=r"must be >= 0, got -1 N/\(m\*s\)$"):
        PRESETS["weak-noise"].with_gains(k_I=-1.0)
    assert _schema.shown_unit("controller.k_x", "nN/nm") == "N/m"
    assert _schema.shown_unit("plant.force_noise_asd", "nN*s**0.5") == "nN/Hz**0.5"
    assert _schema.shown_unit("t_end", "s") == "s"
