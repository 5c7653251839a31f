"""``SimResult``: an ensemble backed by an xarray Dataset, with statistics, plot and netCDF."""

from __future__ import annotations

import html
import math
import warnings
from dataclasses import fields
from datetime import UTC, datetime
from typing import Any

import numpy as np
import xarray as xr

from .._io import atomic_path
from .._version import __version__
from ..plot import PlotHandle

__all__ = ["SimResult", "SimPlot", "PANELS", "REASONS", "build_dataset", "MIN_STATIONARY_PATHS",
           "NETCDF_ENGINE"]

#: Surviving paths :meth:`SimResult.stationary` needs: the jackknife standard error of the
#: variance leaves one path out and still needs two (with 2 paths every per-path share of the
#: variance is the same number, and the old spread-of-shares error came out as 3.6e-19 nm).
MIN_STATIONARY_PATHS = 3

#: Failure code -> reason (``ok`` for a path that reached ``t_end``).
REASONS = {0: "ok", 1: "v<=0", 2: "non-finite", 3: "diverged", 4: "newton-failed", 5: "unresolved",
           6: "saturated"}

_VARS = {
    "x": ("nm", "tip position"),
    "v": ("nm/s", "tip velocity at the output time (see attrs v_meaning)"),
    "v_avg": ("nm/s", "mean velocity over the preceding output interval (initial velocity at t = 0)"),
    "u": ("nm", "control (stage position) applied from this time on"),
    "xhat": ("nm", "position estimate of the controller (NaN when it has none)"),
    "F_p": ("nN", "pushing force k_c,true (u - x)"),
}
_SI = {"nm": ("m", 1e-9), "nm/s": ("m/s", 1e-9), "nN": ("N", 1e-9), "s": ("s", 1.0)}

_V_MEANING = {
    "inertial": "instantaneous velocity sample at the output time: exact in law for the linearized "
                "oscillator at any step with the exponential scheme; for euler/implicit at steps far "
                "above m/F'(v) it is not the instantaneous velocity (use v_avg)",
    "overdamped": "slaved velocity V(F_ext) at the output time; the overdamped model has no "
                  "instantaneous velocity (use v_avg for the mean velocity)",
}


#: The one netCDF engine (netCDF4-python, a dependency).
NETCDF_ENGINE = "netcdf4"


def _attr(value: Any) -> Any:
    """A netCDF attribute value: numbers and strings as they are, booleans as 0/1."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, int | float | str | np.integer | np.floating):
        return value
    return str(value)


#: CF flag names of ``status_code`` (blank-separated words, CF section 3.5).
_FLAG_MEANINGS = " ".join(("ok", "velocity_not_positive", "non_finite", "diverged", "newton_failed",
                           "unresolved", "saturated"))

_REFERENCE = ("J. Zhang, R.-B. Wu, L. Miao, N. Xi, C.-W. Li, Y.-C. Wang, T.-J. Tarn, Suppressing nano-scale "
              "stick-slip motion by feedback, Journal of Applied Physics (2012), doi:10.1063/1.3692567")


def build_dataset(out, times, v_star, status, tfail, diag, info) -> xr.Dataset:
    """Assemble the Dataset; samples after a path's failure time are NaN.

    The Dataset follows the CF conventions (``Conventions = "CF-1.10"``): every variable has
    ``units`` (UDUNITS spelling; counts and codes ``"1"``) and ``long_name``; ``status_code``
    carries ``flag_values``/``flag_meanings``. No CF ``standard_name`` exists for these quantities
    (the time axis is relative to the start of the run, not to an epoch, so it is marked
    ``axis = "T"`` without the ``time`` standard name). Provenance in the global attributes: the
    design as TOML text (``design_toml``, which :func:`nanofb.loads_design` reads back equal), seed,
    scheme, steps, controller, ``nanofb_version``, ``history``. A setting that is ``None``
    (e.g. ``step_v_floor``: automatic) is left out, never written as the string ``"None"``.
    """
    P = status.shape[0]
    dead = (status != 0)[:, None] & (times[None, :] > np.where(np.isnan(tfail), np.inf, tfail)[:, None])
    data = {}
    for name, (unit, desc) in _VARS.items():
        arr = np.where(dead, np.nan, out[name])
        data[name] = (("path", "time"), arr, {"units": unit, "long_name": desc})
    data["x_star"] = (("time",), v_star * times, {"units": "nm", "long_name": "desired position v* t"})
    data["status"] = (("path",), np.array([REASONS[int(s)] for s in status]), {"long_name": "path status"})
    data["status_code"] = (("path",), status.astype(np.int64), {
        "long_name": "0 ok, else failure code", "units": "1",
        "flag_values": np.array(sorted(REASONS), dtype=np.int64), "flag_meanings": _FLAG_MEANINGS})
    data["failure_time"] = (("path",), tfail, {"units": "s", "long_name": "start of the failing step"})
    for name, arr in diag.items():
        data[name] = (("path",), np.asarray(arr), {"long_name": name.replace("_", " "), "units": "1"})
    coords = {
        "path": ("path", int(info.get("first_path", 0)) + np.arange(P),
                 {"long_name": "path index in the seed's random streams", "units": "1"}),
        "time": ("time", times, {"units": "s", "long_name": "time since the start of the run", "axis": "T"}),
    }
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.10",
        "title": f"nanofb ensemble of design {info['design']!r} under the {info['controller']} controller",
        "source": f"nanofb {__version__} (nanofb.sim.simulate)",
        "history": f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ}: nanofb {__version__} simulate",
        "references": _REFERENCE,
        "nanofb_version": __version__,
    }
    for key, value in info.items():
        if key == "step":
            for f in fields(value):
                if getattr(value, f.name) is not None:
                    attrs[f"step_{f.name}"] = _attr(getattr(value, f.name))
        elif value is not None:
            attrs[key] = _attr(value)
    attrs["v_meaning"] = _V_MEANING[info["model"]]
    attrs["units_system"] = "nm, nN, s, kg (1 nN = 1 kg nm/s^2)"
    return xr.Dataset(data, coords=coords, attrs=attrs)


#: The handle :meth:`SimResult.plot` returns (the one handle type of every ``.plot()``).
SimPlot = PlotHandle

#: Panels :meth:`SimResult.plot` can draw: variable -> label.
PANELS = {"x": "x - x*", "v_avg": "mean velocity", "v": "velocity", "F_p": "pushing force", "u": "u - x*",
          "xhat": "xhat - x*"}


class SimResult:
    """Result of :func:`nanofb.sim.simulate`.

    Attributes
    ----------
    ds : xarray.Dataset
        Dims ``(path, time)``: ``x, v, v_avg, u, xhat, F_p`` (internal units in
        each variable's ``units`` attr), ``x_star(time)``, per path ``status``,
        ``status_code``, ``failure_time`` and step counters; run settings in
        ``ds.attrs``.
    """

    def __init__(self, ds: xr.Dataset):
        self.ds = ds

    def __repr__(self) -> str:
        a = self.ds.attrs
        return (f"SimResult({a['n_paths']} paths, t_end={a['t_end']:g} s, controller={a['controller']}, "
                f"model={a['model']}, friction={a['friction']}, ok={self.n_ok})")

    def _repr_html_(self) -> str:
        """Jupyter: the run in one line, the status counts, then the Dataset's own HTML view."""
        head = html.escape(f"{self!r}; status {self.status_counts()}")
        body = self.ds._repr_html_()
        return f'<div class="nanofb-sim"><p style="font-family:monospace">{head}</p>{body}</div>'

    # ------------------------------------------------------------ status
    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of paths that reached ``t_end``."""
        return self.ds["status_code"].values == 0

    @property
    def n_ok(self) -> int:
        """Number of paths that reached ``t_end``."""
        return int(self.ok.sum())

    @property
    def success(self) -> bool:
        """True when every path reached ``t_end``."""
        return bool(self.ok.all())

    def status_counts(self) -> dict[str, int]:
        """Number of paths per status."""
        vals, cnt = np.unique(self.ds["status"].values, return_counts=True)
        return {str(k): int(c) for k, c in zip(vals, cnt, strict=True)}

    # ------------------------------------------------------------ statistics
    def mean(self, name: str = "x") -> xr.DataArray:
        """Ensemble mean over paths alive at each time."""
        return self.ds[name].mean("path", skipna=True)

    def var(self, name: str = "x") -> xr.DataArray:
        """Ensemble variance (``ddof = 1``) over paths alive at each time."""
        return self.ds[name].var("path", ddof=1, skipna=True)

    def stationary(self, window: tuple[float, float] | None = None) -> dict[str, Any]:
        """Stationary statistics over a time window, from the paths that reached ``t_end``.

        The mean tracking error is the ensemble-and-time average of
        ``x - x*``, its standard error the spread of the per-path time
        averages over ``sqrt(P)``; ``sigma_x`` is the square root of the time
        average ``V`` of the ensemble variance of ``x``. The standard error of
        ``V`` is the jackknife over the independent paths,
        ``sqrt((P-1)/P sum_i (V_(-i) - mean V_(-i))^2)`` with ``V_(-i)`` the same
        estimate without path ``i`` (Efron & Stein 1981), and that of
        ``sigma_x`` is ``se(V)/(2 sigma_x)``. Both need
        :data:`MIN_STATIONARY_PATHS` surviving paths. The jackknife is
        conservative with few paths: on white Gaussian data its RMS is 1.39,
        1.13 and 1.02 times the true spread of ``V`` at 3, 5 and 20 paths
        (about ``sqrt((P-1)/(P-2))``; ``tests/test_robust_cli.py``).

        Parameters
        ----------
        window : (float, float) or None
            Time window [s]; default the second half of the run.

        Returns
        -------
        dict
            In one unit system, the simulator's (nm, nm/s, s; each key names its unit):
            ``window_s``, ``n_paths``, ``n_times``, ``mean_error_nm``,
            ``mean_error_se_nm``, ``var_x_nm2``, ``var_x_se_nm2``, ``sigma_x_nm``,
            ``sigma_x_se_nm``, ``sigma_v_nm_per_s``, ``mean_velocity_nm_per_s`` and
            ``v_meaning``.

        Raises
        ------
        ValueError
            Fewer than :data:`MIN_STATIONARY_PATHS` paths reached ``t_end``, or
            no output lies in the window.
        """
        t = self.ds["time"].values
        if window is None:
            window = (0.5 * t[-1], t[-1])
        t0, t1 = float(window[0]), float(window[1])
        sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
        ok = self.ok
        P = int(ok.sum())
        if P < MIN_STATIONARY_PATHS or sel.sum() < 1:
            raise ValueError(f"stationary statistics need >= {MIN_STATIONARY_PATHS} surviving paths "
                             f"(got {P}) and outputs in the window ({t0:g}, {t1:g}) s")
        e = self.ds["x"].values[ok][:, sel] - self.ds["x_star"].values[sel][None, :]
        v = self.ds["v"].values[ok][:, sel]
        va = self.ds["v_avg"].values[ok][:, sel]
        per_path = e.mean(axis=1)
        mean_err = float(per_path.mean())
        se_mean = float(per_path.std(ddof=1) / math.sqrt(P))
        var_x = float(e.var(axis=0, ddof=1).mean())
        sig_x = math.sqrt(var_x)
        s1, s2 = e.sum(axis=0), (e * e).sum(axis=0)
        loo = ((s2[None, :] - e * e - (s1[None, :] - e) ** 2 / (P - 1)) / (P - 2)).mean(axis=1)
        se_var = float(math.sqrt((P - 1) / P * float(((loo - loo.mean()) ** 2).sum())))
        sig_v = math.sqrt(float(v.var(axis=0, ddof=1).mean()))
        mv = float(va.mean())
        return {
            "window_s": [t0, t1],
            "n_paths": P,
            "n_times": int(sel.sum()),
            "mean_error_nm": mean_err,
            "mean_error_se_nm": se_mean,
            "var_x_nm2": var_x,
            "var_x_se_nm2": se_var,
            "sigma_x_nm": sig_x,
            "sigma_x_se_nm": se_var / (2 * sig_x) if sig_x > 0 else 0.0,
            "sigma_v_nm_per_s": sig_v,
            "mean_velocity_nm_per_s": mv,
            "v_meaning": self.ds.attrs["v_meaning"],
        }

    def summary(self, window: tuple[float, float] | None = None) -> dict[str, Any]:
        """One JSON-ready dict: run settings, status counts, stationary statistics, wall time.

        The ``stationary`` entry holds the keys ``window_s``, ``n_paths``, ``mean_error_nm``,
        ``mean_error_se_nm``, ``sigma_x_nm`` and ``sigma_x_se_nm`` of :meth:`stationary` (the same
        unit system), or ``error`` when too few paths survived.
        """
        a = self.ds.attrs
        out = {
            "design": a["design"], "controller": a["controller"], "model": a["model"],
            "friction": a["friction"], "scheme": a["scheme"], "paths": int(a["n_paths"]),
            "t_end_s": float(a["t_end"]), "dt_s": float(a["dt"]), "Ts_s": float(a["Ts"]),
            "seed": int(a["seed"]), "status": self.status_counts(),
            "wall_time_s": float(a["wall_time_s"]),
            "steps_per_path": float(self.ds["steps"].mean()),
            "unresolved_fraction": float(self.ds["unresolved"].sum() / max(int(self.ds["steps"].sum()), 1)),
        }
        if "loop_roots_max" in self.ds:
            out["loop_roots_max"] = int(self.ds["loop_roots_max"].max())
            out["loop_nonunique_fraction"] = float(self.ds["loop_nonunique_fraction"].mean())
        try:
            st = self.stationary(window)
        except ValueError as exc:
            out["stationary"] = {"error": str(exc)}
        else:
            keys = ("window_s", "n_paths", "mean_error_nm", "mean_error_se_nm", "sigma_x_nm", "sigma_x_se_nm")
            out["stationary"] = {k: st[k] for k in keys}
        return out

    # ------------------------------------------------------------ output
    def to_netcdf(self, path) -> None:
        """Write the Dataset to a netCDF4 file (netCDF4-python), atomically.

        The file is written beside ``path`` and renamed into place
        (:func:`nanofb._io.atomic_path`): an interrupted write leaves an existing file intact.
        """
        with atomic_path(path) as tmp:
            self.ds.to_netcdf(tmp, engine=NETCDF_ENGINE)

    @classmethod
    def from_netcdf(cls, path) -> SimResult:
        """Read a result written by :meth:`to_netcdf`."""
        with xr.open_dataset(path, engine=NETCDF_ENGINE) as ds:
            return cls(ds.load())

    def plot(self, ax: Any = None, *, panels: tuple[str, ...] = ("x", "v_avg", "F_p"), n_show: int = 5,
             si: bool = False) -> PlotHandle:
        """Plot tracking error, velocity and pushing force: mean, +-1 sd band and a few paths.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of Axes, optional
            Where to draw: one Axes per panel, or a single Axes for the first panel alone.
            Default a new figure with one row per panel.
        panels : tuple of str
            Variables to draw, from ``x`` (as ``x - x*``), ``v_avg``, ``v``, ``F_p``, ``u`` and
            ``xhat`` (the last two relative to ``x*``).
        n_show : int
            Number of individual paths drawn thinly.
        si : bool
            Axes in SI units instead of nm, nN.

        Returns
        -------
        PlotHandle
            Figure, the Axes (an array, one per panel, or the single Axes given) and the
            layers ``"paths"``, ``"mean"`` and ``"band"``.
        """
        unknown = [p for p in panels if p not in PANELS]
        if unknown or not panels:
            raise ValueError(f"panels: unknown {unknown or panels!r}; known: {', '.join(PANELS)}")
        single = ax is not None and not isinstance(ax, list | tuple | np.ndarray)
        if ax is None:
            import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

            fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(7, 2.3 * len(panels) + 0.1),
                                     squeeze=False)
            axes = axes[:, 0]
        else:
            axes = np.asarray([ax] if single else list(ax), dtype=object)
            if single:
                panels = panels[:1]
            if len(axes) != len(panels):
                raise ValueError(f"ax: got {len(axes)} Axes for {len(panels)} panels {panels}")
            fig = axes[0].figure
        handle = PlotHandle(fig, axes[0] if single else axes)
        t = self.ds["time"].values
        for axis, name in zip(axes, panels, strict=True):
            unit = self.ds[name].attrs["units"]
            arr = self.ds[name].values
            if name in ("x", "u", "xhat"):
                arr = arr - self.ds["x_star"].values[None, :]
            f = _SI[unit][1] if si else 1.0
            shown_unit = _SI[unit][0] if si else unit
            for p in range(min(n_show, arr.shape[0])):
                handle.add("paths", axis.plot(t, f * arr[p], lw=0.5, alpha=0.5, color="0.5"))
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns after every path failed
                m = np.nanmean(arr, axis=0) if np.isfinite(arr).any() else np.zeros_like(t)
                s = np.nanstd(arr, axis=0) if np.isfinite(arr).any() else np.zeros_like(t)
            handle.add("mean", axis.plot(t, f * m, color="C0", label="ensemble mean"))
            handle.add("band", axis.fill_between(t, f * (m - s), f * (m + s), color="C0", alpha=0.2,
                                                 label="+-1 sd"))
            axis.set_ylabel(f"{PANELS[name]} [{shown_unit}]")
        axes[0].legend(loc="best", fontsize="small")
        axes[-1].set_xlabel("t [s]")
        a = self.ds.attrs
        title = f"{a['design']}: {a['controller']}, {a['model']}, {a['friction']} ({self.n_ok} ok paths)"
        if single:
            axes[0].set_title(title, fontsize=9)
        else:
            fig.suptitle(title)
        return handle
