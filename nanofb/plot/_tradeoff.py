"""Plot of a :class:`~nanofb.design.Tradeoff`: best predicted ``sigma_x`` and slip index per series."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._handle import PlotHandle

__all__ = ["plot_tradeoff"]

_COLORS = {"direct": "tab:blue", "kalman": "tab:orange"}


def plot_tradeoff(result: Any, ax: Any = None) -> PlotHandle:
    """Draw a trade-off: ``sigma_x`` [nm] (log-log) and the slip index against the quantity.

    ``ax``: two Axes (``sigma_x``, index), one Axes (``sigma_x`` only) or ``None`` (a new figure with
    both). One line per estimator (colour) and feed-forward (solid on, dashed off); a filled marker
    where that candidate meets every predicted item (score ``< 1``). Layers: ``"sigma_x"`` and
    ``"slip_index"`` (one line per series, in :meth:`Tradeoff.series` order), ``"spec"`` (the
    ``sigma_x_max`` line), ``"threshold"``, ``"own"`` (the design's value), ``"validated"``.
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
        a_sig, a_idx = axes
    elif hasattr(ax, "plot"):
        a_sig, a_idx, fig = ax, None, ax.figure
    else:
        a_sig, a_idx = ax
        fig = a_sig.figure
    h = PlotHandle(fig, a_sig if a_idx is None else np.array([a_sig, a_idx], dtype=object))
    for (est, ff), pts in result.series().items():
        x = np.array([p.value for p in pts])
        style = {"color": _COLORS.get(est, None), "ls": "-" if ff else "--",
                 "label": f"{est}, feed-forward {'on' if ff else 'off'}"}
        h.add("sigma_x", a_sig.plot(x, [p.sigma_x for p in pts], **style))
        meets = np.array([p.score < 1.0 for p in pts])
        a_sig.plot(x[meets], np.array([p.sigma_x for p in pts])[meets], "o", color=style["color"], ms=4)
        a_sig.plot(x[~meets], np.array([p.sigma_x for p in pts])[~meets], "o", mfc="none",
                   color=style["color"], ms=4)
        if a_idx is not None:
            h.add("slip_index", a_idx.plot(x, [p.slip_index for p in pts], marker="o", ms=3, **style))
    h.add("spec", a_sig.axhline(result.sigma_x_max, color="tab:red", lw=1.2,
                                label=f"spec sigma_x_max = {result.sigma_x_max:.3g} nm"))
    for a in (a_sig, a_idx):
        if a is None:
            continue
        if result.own_value > 0:
            h.add("own", a.axvline(result.own_value, color="0.4", ls=":", lw=1, label="this design"))
        for v in result.validated:
            y = v.sigma_x if a is a_sig else v.slip_index
            h.add("validated", a.plot([v.value], [y], "*", ms=12, color=_COLORS.get(v.estimator, "k"),
                                      mfc=None if v.validated else "none",
                                      label=f"simulated ({'validated' if v.validated else 'NOT validated'})"))
        a.set_xscale("log")
        a.set_xlabel(result.label)
    a_sig.set_yscale("log")
    a_sig.set_ylabel("best predicted sigma_x [nm]")
    a_sig.set_title(f"{result.design}: sigma_x against {result.quantity}")
    a_sig.legend(fontsize=7)
    if a_idx is not None:
        h.add("threshold", a_idx.axhline(result.stick_slip_threshold, color="tab:red", lw=1.2,
                                         label=f"stick-slip threshold {result.stick_slip_threshold:g}"))
        a_idx.set_ylabel("lowest predicted stick-slip index [1]")
        a_idx.set_title("stick-slip index (quasi-static lattice orbit)")
        a_idx.legend(fontsize=7)
    return h
