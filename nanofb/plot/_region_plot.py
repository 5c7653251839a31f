"""Region plots: nominal, paper, exact robust, Monte Carlo and Floquet layers."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .._inputs import GAIN_AXES
from ._handle import PlotHandle

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_region", "axis_label"]

_COLORS = {"nominal": "0.15", "paper": "tab:orange", "robust": "tab:green", "floquet": "tab:purple"}



def region_axes(result: Any, ax: Axes | None, *,
                figsize: tuple[float, float]) -> tuple[Any, Axes, PlotHandle]:
    """The figure, axes and handle of a region plot: a new figure when ``ax`` is None, the axes'
    scales from ``result.x_log`` / ``result.y_log``."""
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    if result.x_log:
        ax.set_xscale("log")
    if result.y_log:
        ax.set_yscale("log")
    return fig, ax, PlotHandle(fig, ax)

def axis_label(name: str) -> str:
    """``"$k_x$ [N/m]"`` style label of a region axis."""
    axis = GAIN_AXES.get(name)
    return f"{axis.tex} [{axis.unit}]" if axis is not None else f"{name} [?]"


def _fill(ax: Any, x: np.ndarray, y: np.ndarray, mask: np.ndarray, **kw: Any) -> list:
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    if mask.all():  # contourf draws nothing for a constant field: fill the whole plane
        kw = dict(kw)
        colors = kw.pop("colors", None)
        if colors is not None:
            kw["color"] = colors[0] if isinstance(colors, list | tuple) else colors
        return [ax.fill_between([x[0], x[-1]], y[0], y[-1], **kw)]
    return [ax.contourf(x, y, mask.astype(float), levels=[0.5, 1.5], **kw)]


def _edge(ax: Any, x: np.ndarray, y: np.ndarray, mask: np.ndarray, **kw: Any) -> list:
    mask = np.asarray(mask, dtype=bool)
    if mask.all() or not mask.any():
        return []
    return [ax.contour(x, y, mask.astype(float), levels=[0.5], **kw)]


def plot_region(result: Any, ax: Axes | None = None) -> PlotHandle:
    """Draw a :class:`~nanofb.analysis.RegionResult`.

    Layers (keys of :attr:`PlotHandle.lines`): ``"nominal-fill"`` (stable by
    eigenvalues), ``"nominal"`` (analytic Routh-Hurwitz boundary), ``"paper"``
    (the paper's sufficient robust bound), ``"robust"`` (exact robust set),
    ``"robust-other"`` (the other phase model), ``"monte_carlo"``,
    ``"floquet"``, ``"frozen"``, ``"design"``.

    Parameters
    ----------
    result : RegionResult
    ax : matplotlib Axes, optional

    Returns
    -------
    PlotHandle
    """
    from matplotlib.lines import Line2D  # matplotlib is slow to import: only when drawing
    from matplotlib.patches import Patch

    own_figure = ax is None
    fig, ax, h = region_axes(result, ax, figsize=(10, 5.5))
    x, y = result.x, result.y
    legend: list[Any] = []

    h.add("nominal-fill", _fill(ax, x, y, result.eig_stable, colors=["#c6dbef"], alpha=0.6))
    legend.append(Patch(color="#c6dbef", alpha=0.6, label="nominal stable (eigenvalues)"))
    nominal = [c for c in result.curves if c.kind == "nominal"]
    for c in nominal:
        h.add("nominal", ax.plot(c.x, c.y, color=_COLORS["nominal"], lw=1.6))
    if nominal:
        legend.append(Line2D([], [], color=_COLORS["nominal"], lw=1.6,
                             label="nominal Routh-Hurwitz boundary"))

    if result.paper_robust is not None:
        h.add("paper", _edge(ax, x, y, result.paper_robust, colors=_COLORS["paper"], linestyles="--",
                             linewidths=1.4))
        for c in (c for c in result.curves if c.kind == "paper"):
            h.add("paper", ax.plot(c.x, c.y, color=_COLORS["paper"], ls="--", lw=1.4))
        legend.append(Line2D([], [], color=_COLORS["paper"], ls="--", lw=1.4,
                             label="paper's sufficient robust bound"))

    if result.robust_phase is not None:
        main = result.robust[result.robust_phase]
        h.add("robust", _fill(ax, x, y, main, colors=[_COLORS["robust"]], alpha=0.35))
        for c in (c for c in result.curves if c.kind == "robust"):
            h.add("robust", ax.plot(c.x, c.y, color=_COLORS["robust"], lw=1.8))
        legend.append(Patch(color=_COLORS["robust"], alpha=0.35,
                            label=f"exact robust set ({result.robust_phase} phases)"))
        others = [k for k in result.robust if k != result.robust_phase]
        for k in others:
            for c in (c for c in result.curves if c.kind == f"robust-{k}"):
                h.add("robust-other", ax.plot(c.x, c.y, color="darkgreen", ls=":", lw=1.8))
            legend.append(Line2D([], [], color="darkgreen", ls=":", lw=1.8,
                                 label=f"exact robust ({k} phases)"))

    mc = result.monte_carlo
    if mc is not None:
        mx, my = np.asarray(mc["x"]), np.asarray(mc["y"])
        stable = np.asarray(mc["mc_stable"], dtype=bool)
        h.add("monte_carlo", ax.plot(mx[stable], my[stable], ".", color="darkgreen", ms=2.5))
        h.add("monte_carlo", ax.plot(mx[~stable], my[~stable], ".", color="0.6", ms=2))
        legend.append(Line2D([], [], ls="", marker=".", color="darkgreen",
                             label=f"Monte Carlo: all {mc['n_samples']} samples stable"))
        legend.append(Line2D([], [], ls="", marker=".", color="0.6", label="Monte Carlo: a sample unstable"))

    fl = result.floquet
    if fl is not None:
        differ = fl.stable & ~fl.frozen_stable
        h.add("floquet", _fill(ax, fl.x, fl.y, differ, colors=[_COLORS["floquet"]], alpha=0.18))
        h.add("floquet", _edge(ax, fl.x, fl.y, fl.stable, colors=_COLORS["floquet"], linewidths=1.8))
        h.add("frozen", _edge(ax, fl.x, fl.y, fl.frozen_stable, colors=_COLORS["floquet"], linestyles="--"))
        legend.append(Line2D([], [], color=_COLORS["floquet"], lw=1.8, label="Floquet stability boundary"))
        legend.append(Line2D([], [], color=_COLORS["floquet"], ls="--", label="frozen-time boundary"))
        legend.append(Patch(color=_COLORS["floquet"], alpha=0.18,
                            label="Floquet-stable, frozen-time unstable"))

    x0, y0 = result.design_point
    h.add("design", ax.plot([x0], [y0], marker="*", ms=14, color="crimson", mec="k", ls=""))
    legend.append(Line2D([], [], marker="*", ms=12, color="crimson", mec="k", ls="", label="design point"))
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_xlabel(axis_label(result.x_name))
    ax.set_ylabel(axis_label(result.y_name))
    ax.set_title(f"stability region: {result.design.name}")
    if own_figure:  # room was made for it: beside the axes
        ax.legend(handles=legend, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    else:  # a user's Axes may fill its figure: a legend beside it would be cut off
        ax.legend(handles=legend, fontsize=7, loc="best", framealpha=0.9)
    return h
