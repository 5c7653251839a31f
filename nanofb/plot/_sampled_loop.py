"""Plots of the sampled-loop analysis: one design (z-plane, radius over the lattice phase) and regions."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._handle import PlotHandle
from ._region_plot import _edge, region_axes

__all__ = ["plot_sampled_loop", "plot_sampled_region"]

_LABELS = {
    "k_x": "$k_x$",
    "k_I": "$k_I$",
    "T": "$T$",
    "gamma_ft": r"$\gamma_{ft}$",
    "Ts": "$T_s$",
    "tau": r"$\tau$",
}


def _fill(ax: Any, x: np.ndarray, y: np.ndarray, mask: np.ndarray, color: str, alpha: float) -> list:
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    if mask.all():
        return [ax.fill_between([x[0], x[-1]], y[0], y[-1], color=color, alpha=alpha, lw=0)]
    return [ax.contourf(x, y, mask.astype(float), levels=[0.5, 1.5], colors=[color], alpha=alpha)]


def _split_jumps(cx: np.ndarray, cy: np.ndarray, x: np.ndarray, y: np.ndarray, x_log: bool, y_log: bool,
                 cells: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """Break a bisected polyline where it jumps between branches (more than ``cells`` grid cells)."""
    def norm(v: np.ndarray, a: np.ndarray, log: bool) -> np.ndarray:
        f = np.log if log else (lambda u: u)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (f(v) - f(a[0])) / (f(a[-1]) - f(a[0])) * (a.size - 1)

    u, w = norm(np.asarray(cx, float), x, x_log), norm(np.asarray(cy, float), y, y_log)
    jump = np.hypot(np.diff(u), np.diff(w)) > cells
    idx = np.nonzero(jump)[0] + 1
    return np.insert(np.asarray(cx, float), idx, np.nan), np.insert(np.asarray(cy, float), idx, np.nan)


def plot_sampled_loop(result: Any, ax: Any = None) -> PlotHandle:
    """Draw a :class:`~nanofb.analysis.SampledLoopResult`.

    Without ``ax``: two panels, the eigenvalues at the worst phase against the unit circle and the
    spectral radius over the frozen phases (with the periodic per-sample growth). With ``ax``: the
    radius panel only. Layers: ``"unit_circle"``, ``"eigenvalues"``, ``"radius"``, ``"periodic"``,
    ``"one"``.
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    if ax is None:
        fig, (az, ar) = plt.subplots(1, 2, figsize=(10, 4.4))
        h = PlotHandle(fig, (az, ar))
        t = np.linspace(0, 2 * np.pi, 361)
        h.add("unit_circle", az.plot(np.cos(t), np.sin(t), color="0.5", lw=1))
        z = np.asarray(result.eigenvalues)
        z = z[np.isfinite(z)]
        color = "tab:green" if result.stable else "tab:red"
        h.add(
            "eigenvalues",
            az.plot(
                z.real,
                z.imag,
                "x",
                ms=8,
                mew=2,
                color=color,
                ls="",
                label=f"worst phase {result.worst_phase:.2f} rad",
            ),
        )
        lim = max(1.15, 1.1 * float(np.abs(z).max()) if z.size else 1.15)
        az.set_xlim(-lim, lim)
        az.set_ylim(-lim, lim)
        az.set_aspect("equal")
        az.set_xlabel("Re z")
        az.set_ylabel("Im z")
        az.legend(fontsize=8, loc="lower left")
        az.set_title("one-sample map")
    else:
        ar, fig = ax, ax.figure
        h = PlotHandle(fig, ar)
    ph = np.append(result.phases, 2 * np.pi) if result.phases.size > 1 else result.phases
    rad = np.append(result.radius, result.radius[0]) if result.phases.size > 1 else result.radius
    h.add("radius", ar.plot(ph, rad, "o-", color="tab:blue", ms=4, label="frozen phase"))
    h.add("one", ar.axhline(1.0, color="0.3", ls="--", lw=1))
    if result.periodic_radius is not None:
        h.add(
            "periodic",
            ar.axhline(
                result.periodic_radius,
                color="tab:purple",
                lw=1.5,
                label=f"periodic, per sample ({result.periodic_radius:.6g})",
            ),
        )
    ar.set_xlabel("controller lattice phase $2\\pi x^*/a$ [rad]")
    ar.set_ylabel("spectral radius [1]")
    ar.legend(fontsize=8)
    ff = "on" if result.feedforward else "off"
    ar.set_title(f"{result.design.name}: {result.estimator}, feed-forward {ff}, Ts = {result.Ts:g} s")
    return h


def plot_sampled_region(result: Any, ax: Any = None) -> PlotHandle:
    """Draw a :class:`~nanofb.analysis.SampledRegionResult`.

    Layers: ``"continuous-fill"`` and ``"continuous"`` (its boundary), ``"sampled-fill"``,
    ``"sampled"`` (grid boundary and bisected curves), ``"design"``.
    """
    from matplotlib.lines import Line2D  # matplotlib is slow to import: only when drawing
    from matplotlib.patches import Patch

    fig, ax, h = region_axes(result, ax, figsize=(9.5, 5.5))
    x, y = result.x, result.y
    legend: list[Any] = []
    h.add("continuous-fill", _fill(ax, x, y, result.continuous_stable, "#c6dbef", 0.6))
    h.add(
        "continuous", _edge(ax, x, y, result.continuous_stable, colors="0.2", linestyles="--", linewidths=1.4)
    )
    legend.append(Patch(color="#c6dbef", alpha=0.6, label="continuous time, xhat = x: stable"))
    h.add("sampled-fill", _fill(ax, x, y, result.stable, "tab:green", 0.3))
    legend.append(
        Patch(color="tab:green", alpha=0.3, label=f"sampled loop stable at all {result.n_phases} phases")
    )
    if result.curves:
        for c in result.curves:
            cx, cy = _split_jumps(c.x, c.y, x, y, result.x_log, result.y_log)
            h.add("sampled", ax.plot(cx, cy, color="darkgreen", lw=1.8))
    else:
        h.add("sampled", _edge(ax, x, y, result.stable, colors="darkgreen", linewidths=1.8))
    legend.append(Line2D([], [], color="darkgreen", lw=1.8, label="sampled: spectral radius = 1"))
    x0, y0 = result.design_point
    if np.isfinite(x0) and np.isfinite(y0):
        h.add("design", ax.plot([x0], [y0], marker="*", ms=14, color="crimson", mec="k", ls=""))
        legend.append(
            Line2D([], [], marker="*", ms=12, color="crimson", mec="k", ls="", label="design point")
        )
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_xlabel(f"{_LABELS.get(result.x_name, result.x_name)} [{result.unit(result.x_name)}]")
    ax.set_ylabel(f"{_LABELS.get(result.y_name, result.y_name)} [{result.unit(result.y_name)}]")
    ff = "on" if result.feedforward else "off"
    ax.set_title(f"sampled-loop region: {result.design.name}, {result.estimator}, feed-forward {ff}")
    ax.legend(handles=legend, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    return h
