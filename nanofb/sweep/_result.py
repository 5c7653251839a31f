"""``SweepResult``: the cells of a sweep as an xarray Dataset with dims = the swept keys."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .._design_file import loads_design
from .._io import atomic_path
from .._params import Design
from ..sim import NETCDF_ENGINE, REASONS
from ._axes import SweepAxis, cf_comment, cf_units
from ._cells import METRICS, STICK_SLIP_FLAGS
from ._plot import plot_sweep

__all__ = ["SweepResult", "sweep_dataset"]

_STATUSES = tuple(REASONS.values())


def sweep_dataset(axes: tuple[SweepAxis, ...], records: dict[int, dict[str, Any]],
                  attrs: dict[str, Any]) -> xr.Dataset:
    """Assemble the records (cell ``i = iy * nx + ix``) into a Dataset over ``(y, x)`` (or ``(x,)``)."""
    dims = tuple(a.key for a in reversed(axes))
    shape = tuple(len(a.values) for a in reversed(axes))
    n = int(np.prod(shape))
    if sorted(records) != list(range(n)):
        raise ValueError(f"need one record per cell 0..{n - 1}, got {len(records)}")
    recs = [records[i] for i in range(n)]
    data: dict[str, Any] = {}
    for name, (unit, desc) in METRICS.items():
        arr = np.array([np.nan if r[name] is None else float(r[name]) for r in recs]).reshape(shape)
        data[name] = (dims, arr, {"units": unit, "long_name": desc})
    flags = np.array(list(STICK_SLIP_FLAGS), dtype=np.int8)
    data["stick_slip"] = (dims, np.array([r["stick_slip"] for r in recs], dtype=np.int8).reshape(shape),
                          {"long_name": "stick-slip verdict of nanofb.report.stick_slip",
                           "flag_values": flags, "flag_meanings": " ".join(STICK_SLIP_FLAGS.values())})
    counts = np.array([[int(r["status"].get(s, 0)) for r in recs] for s in _STATUSES], dtype=np.int64)
    data["paths"] = (("status",) + dims, counts.reshape((len(_STATUSES),) + shape),
                     {"units": "1", "long_name": "number of paths by final status"})
    data["failure"] = (dims, np.array([r["failure"] for r in recs], dtype=str).reshape(shape),
                       {"long_name": "why the cell has no statistics (design reason); empty when none"})
    coords: dict[str, Any] = {"status": ("status", np.array(_STATUSES), {"long_name": "path status"})}
    for a in axes:
        meta = {"long_name": f"swept {a.key}", "design_file_unit": a.unit,
                "spacing": "log" if a.log else "linear"}
        cf = cf_units(a.unit)
        if cf is not None:
            meta["units"] = cf
        else:
            meta["comment"] = cf_comment(a.unit)
        coords[a.key] = (a.key, np.array(a.values), meta)
    return xr.Dataset(data, coords=coords, attrs=attrs)


class SweepResult:
    """Result of :func:`nanofb.sweep.sweep`.

    Attributes
    ----------
    ds : xarray.Dataset
        Dims: the swept keys (``(y_key, x_key)``, or ``(x_key,)``) and ``status``. Variables, each with
        its ``units``: ``mean_error``, ``mean_error_se``, ``sigma_x``, ``sigma_x_se`` [nm],
        ``stick_slip_index``, ``stick_slip_noise_floor`` [1], ``stick_slip`` (flags), ``paths``
        (paths per status), ``wall_time`` [s], ``failure`` (text). Each swept key's coordinate holds
        its values in its design-file unit (attribute ``design_file_unit``, e.g. ``N/m``; the same
        spelling in ``units`` where UDUNITS-2 can write it). Attributes: the base design as
        TOML (``design_toml``), ``nanofb_version``, the settings and their ``fingerprint``.
    cells_run, cells_reused : int
        Cells computed by this call, and taken from the store of an earlier one.
    wall_time_s : float
        Wall time of this call.
    """

    def __init__(self, ds: xr.Dataset, *, cells_run: int = 0, cells_reused: int = 0,
                 wall_time_s: float = float("nan")):
        self.ds = ds
        self.cells_run = int(cells_run)
        self.cells_reused = int(cells_reused)
        self.wall_time_s = float(wall_time_s)

    def __repr__(self) -> str:
        dims = " x ".join(f"{k}[{self.ds.sizes[k]}]" for k in self.keys)
        return f"SweepResult({dims}, {self.n_failed} failed cells, controller={self.ds.attrs['controller']})"

    @property
    def keys(self) -> tuple[str, ...]:
        """Swept keys, x first."""
        return tuple(k for k in (self.ds.attrs["x_key"], self.ds.attrs["y_key"]) if k)

    @property
    def design(self) -> Design:
        """The base design (from the ``design_toml`` attribute)."""
        return loads_design(self.ds.attrs["design_toml"], "<sweep design_toml>")

    @property
    def n_failed(self) -> int:
        """Cells with a failure reason."""
        return int((self.ds["failure"].values != "").sum())

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: axes, cells, failures, wall time."""
        a = self.ds.attrs
        fails = self.ds["failure"].values.ravel()
        return {
            "design": a["design_name"], "controller": a["controller"], "paths": int(a["n_paths"]),
            "t_end_s": float(a["t_end"]), "seed": int(a["seed"]),
            "axes": [{"key": k, "unit": self.ds[k].attrs["design_file_unit"], "n": int(self.ds.sizes[k]),
                      "min": float(self.ds[k].min()), "max": float(self.ds[k].max()),
                      "log": self.ds[k].attrs["spacing"] == "log"} for k in self.keys],
            "cells": int(fails.size), "cells_run": self.cells_run, "cells_reused": self.cells_reused,
            "cells_failed": self.n_failed, "failures": sorted({str(f) for f in fails if f})[:10],
            "wall_time_s": self.wall_time_s, "fingerprint": a["fingerprint"],
            "cost": json.loads(a["cost"]),
        }

    def to_netcdf(self, path: str | os.PathLike[str]) -> Path:
        """Write the Dataset to netCDF: a temporary file in the same folder, renamed into place."""
        with atomic_path(path) as tmp:
            self.ds.to_netcdf(tmp, engine=NETCDF_ENGINE)
        return Path(path)

    @classmethod
    def from_netcdf(cls, path: str | os.PathLike[str]) -> SweepResult:
        """Read a result written by :meth:`to_netcdf`."""
        with xr.open_dataset(path, engine=NETCDF_ENGINE) as ds:
            return cls(ds.load())

    def plot(self, metric: str = "sigma_x", *, ax: Any = None, boundary: bool = True) -> Any:
        """Map of ``metric`` over the swept keys (see :func:`nanofb.sweep.plot_sweep`); returns the handle."""
        return plot_sweep(self, metric, ax=ax, boundary=boundary)
