"""Map of a sweep metric, with the linear stability boundary of the same two keys where one exists."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis import stability_region

__all__ = ["SweepPlot", "plot_sweep", "stability_boundary"]

#: Sweep keys that are axes of :func:`nanofb.analysis.stability_region`.
_REGION_AXES = {"controller.k_x": "k_x", "controller.k_I": "k_I", "controller.T": "T",
                "controller.gamma_ft": "gamma_ft"}


@dataclass
class SweepPlot:
    """Handle of :meth:`SweepResult.plot`.

    Attributes
    ----------
    figure, ax : matplotlib objects
    artist : the QuadMesh of a map (or the errorbar container of a one-key sweep)
    colorbar : matplotlib Colorbar or None
    boundary : list of Line2D
        The linear stability boundary drawn (empty when none).
    boundary_note : str
        What the boundary is, or why there is none.
    failed : Line2D or None
        Markers on the cells that failed.
    """

    figure: Any
    ax: Any
    artist: Any
    colorbar: Any
    boundary: list = field(default_factory=list)
    boundary_note: str = ""
    failed: Any = None


def stability_boundary(result: Any) -> tuple[list, str]:
    """Nominal Routh-Hurwitz boundary curves of the two swept keys, and a note.

    From :func:`nanofb.analysis.stability_region` when both keys are among its axes
    (``k_x, k_I, T, gamma_ft``); otherwise no curves and a note saying why.
    """
    keys = result.keys
    if len(keys) != 2:
        return [], "no linear stability boundary: one swept key"
    if not all(k in _REGION_AXES for k in keys):
        return [], (f"no linear stability boundary for {keys[0]} x {keys[1]} "
                    f"(stability_region axes: {', '.join(_REGION_AXES)})")
    xs, ys = (np.asarray(result.ds[k].values, dtype=float) for k in keys)
    if xs.size < 2 or ys.size < 2 or xs[0] < 0 or ys[0] < 0:
        return [], "no linear stability boundary: an axis has < 2 values or negative ones"
    xn, yn = _REGION_AXES[keys[0]], _REGION_AXES[keys[1]]
    region = stability_region(result.design, **{xn: xs, yn: ys}, axes=(xn, yn), robust=False,
                              mc_samples=0, progress=False)
    curves = [c for c in region.curves if c.kind == "nominal" and np.isfinite(c.y).sum() >= 2]
    if not curves:
        ok = region.eig_stable
        where = "stable" if ok.all() else "unstable" if not ok.any() else "mixed"
        return [], f"the nominal linear stability boundary lies outside the swept range (grid {where})"
    return curves, "nominal linear stability boundary (nanofb.analysis.stability_region)"


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    w = np.log(v) if log else v
    mid = 0.5 * (w[1:] + w[:-1])
    e = np.concatenate([[2 * w[0] - mid[0]], mid, [2 * w[-1] - mid[-1]]])
    return np.exp(e) if log else e


def _label(result: Any, name: str) -> str:
    attrs = result.ds[name].attrs
    unit = attrs.get("design_file_unit", attrs.get("units", ""))
    return f"{name} [{unit}]" if unit and unit != "1" else name


def plot_sweep(result: Any, metric: str = "sigma_x", *, ax: Any = None, boundary: bool = True) -> SweepPlot:
    """Draw ``metric`` over the swept keys.

    Two keys: a colour map (log colours when the metric is positive and spans over two decades),
    failed cells marked, the nominal linear stability boundary of the same keys overlaid where
    :func:`stability_boundary` finds one. One key: the metric against the key, with its
    standard error where the result has one.

    Parameters
    ----------
    result : SweepResult
    metric : str
        A variable of ``result.ds`` over the swept keys (``sigma_x``, ``mean_error``,
        ``stick_slip_index``, ``wall_time``, ...).
    ax : matplotlib Axes, optional
    boundary : bool
        Overlay the stability boundary.

    Returns
    -------
    SweepPlot
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing
    from matplotlib import patheffects
    from matplotlib.colors import LogNorm

    ds = result.ds
    keys = result.keys
    if metric not in ds.data_vars or set(ds[metric].dims) != set(keys):
        over = [n for n in ds.data_vars if set(ds[n].dims) == set(keys) and ds[n].dtype.kind in "fi"]
        raise ValueError(f"metric: {metric!r} is not a variable over the swept keys; choose one of "
                         f"{', '.join(over)}")
    fig, ax = (plt.subplots(figsize=(6.4, 4.8)) if ax is None else (ax.figure, ax))
    xk = keys[0]
    xlog = ds[xk].attrs.get("spacing") == "log"
    failed_mask = ds["failure"].values != ""
    title = (f"{ds.attrs['design_name']}: {metric}, {ds.attrs['controller']} controller, "
             f"{int(ds.attrs['n_paths'])} paths x {float(ds.attrs['t_end']):g} s")
    if len(keys) == 1:
        x = ds[xk].values
        y = ds[metric].values.astype(float)
        se = ds[f"{metric}_se"].values if f"{metric}_se" in ds else None
        art = ax.errorbar(x, y, yerr=se, marker="o", ms=3, capsize=2)
        failed = None
        if failed_mask.any():
            (failed,) = ax.plot(x[failed_mask], np.zeros(failed_mask.sum()), "kx", label="failed cell")
            ax.legend(fontsize="small")
        if xlog:
            ax.set_xscale("log")
        ax.set_xlabel(_label(result, xk))
        ax.set_ylabel(_label(result, metric))
        ax.set_title(title, fontsize="medium")
        return SweepPlot(fig, ax, art, None, [], "no linear stability boundary: one swept key", failed)
    yk = keys[1]
    ylog = ds[yk].attrs.get("spacing") == "log"
    z = ds[metric].transpose(yk, xk).values.astype(float)
    good = z[np.isfinite(z)]
    norm = LogNorm(good.min(), good.max()) if good.size and good.min() > 0 and good.max() > 100 * good.min() \
        else None
    ax.set_facecolor("0.85")
    mesh = ax.pcolormesh(_edges(ds[xk].values, xlog), _edges(ds[yk].values, ylog), np.ma.masked_invalid(z),
                         norm=norm, shading="flat")
    cbar = fig.colorbar(mesh, ax=ax, label=_label(result, metric), format="%.3g")
    failed = None
    fm = ds["failure"].transpose(yk, xk).values != ""
    if fm.any():
        X, Y = np.meshgrid(ds[xk].values, ds[yk].values)
        (failed,) = ax.plot(X[fm], Y[fm], "kx", ms=5, label="failed cell (ds.failure)")
    lines: list = []
    note = "boundary not drawn"
    if boundary:
        curves, note = stability_boundary(result)
        for i, c in enumerate(curves):
            label = c.label.split(" (")[0]
            lines += ax.plot(c.x, c.y, color="w", lw=1.8, ls="-" if i == 0 else "--",
                             path_effects=[patheffects.withStroke(linewidth=3.2, foreground="k")],
                             label=f"linear stability boundary: {label}")
    if xlog:
        ax.set_xscale("log")
    if ylog:
        ax.set_yscale("log")
    ax.set_xlim(*_edges(ds[xk].values, xlog)[[0, -1]])
    ax.set_ylim(*_edges(ds[yk].values, ylog)[[0, -1]])
    ax.set_xlabel(_label(result, xk))
    ax.set_ylabel(_label(result, yk))
    ax.set_title(title, fontsize="medium")
    if lines or failed is not None:
        ax.legend(fontsize="x-small", loc="best", framealpha=0.8)
    if not lines:
        ax.text(0.01, 0.01, note, transform=ax.transAxes, fontsize="x-small", va="bottom")
    return SweepPlot(fig, ax, mesh, cbar, lines, note, failed)
