"""Static figures of the tuner: PNG rendering of a panel, and the four-panel snapshot."""

from __future__ import annotations

from io import BytesIO
from typing import TYPE_CHECKING, Any

import numpy as np

from .._schema import FILE_UNITS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .._params import Design
    from ..analysis import RegionResult
    from ..check import CheckResult
    from ._poles import PoleMap
    from ._sim import ShortSim

__all__ = ["new_figure", "render_png", "canvas_png", "legend_below", "tuning_figure"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def new_figure(width: float, height: float) -> Figure:
    """A matplotlib Figure outside pyplot (never registered, so never leaks or warns)."""
    from matplotlib.figure import Figure  # matplotlib is slow to import: only when drawing

    return Figure(figsize=(width, height))


def render_png(fig: Figure, *, dpi: int = 80, tight: bool = False) -> bytes:
    """The figure as PNG bytes (``tight``: crop to the drawn artists, one more drawing pass)."""
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    return buf.getvalue()


def canvas_png(canvas: Any) -> bytes:
    """PNG bytes of what an Agg canvas holds now (no redraw)."""
    from matplotlib.image import imsave  # matplotlib is slow to import: only when drawing

    buf = BytesIO()
    imsave(buf, np.asarray(canvas.buffer_rgba()), format="png")
    return buf.getvalue()


def legend_below(ax: Any, *, ncol: int = 2, fontsize: float = 7) -> None:
    """Move an existing legend of ``ax`` under the axes (for multi-panel figures)."""
    leg = ax.get_legend()
    if leg is None:
        return
    handles = list(leg.legend_handles)
    labels = [t.get_text() for t in leg.get_texts()]
    leg.remove()
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=ncol,
              fontsize=fontsize, frameon=False)


def tuning_figure(design: Design, *, check: CheckResult, poles: PoleMap, region: RegionResult,
                  sim: ShortSim | None = None) -> Figure:
    """The tuner's state as one figure: region with the design point, poles, run, check ratios.

    Parameters
    ----------
    design : Design
        The design shown (title).
    check : CheckResult
    poles : PoleMap
    region : RegionResult
    sim : ShortSim, optional

    Returns
    -------
    matplotlib.figure.Figure
        Not registered with pyplot; a notebook shows it as the cell's value.
    """
    fig = new_figure(13.0, 10.5)
    gs = fig.add_gridspec(2, 2, height_ratios=(1.15, 1.0), hspace=0.55, wspace=0.32)
    ax_r, ax_p = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    ax_s, ax_c = fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])
    region.plot(ax=ax_r)
    legend_below(ax_r)
    poles.plot(ax=ax_p)
    if sim is not None:
        sim.plot(ax=ax_s)
    else:
        ax_s.text(0.5, 0.5, "no simulation", ha="center", va="center", transform=ax_s.transAxes)
        ax_s.set_axis_off()
    check.plot(ax=ax_c)
    ax_c.tick_params(axis="y", labelsize=7)
    c = design.controller
    gains = ", ".join(f"{k} = {getattr(c, k):.3g} {FILE_UNITS[k]}" for k in ("k_x", "k_I", "T", "gamma_ft"))
    fig.suptitle(f"{design.name}: {gains}" + (", with uncertainty" if design.uncertainty else ""),
                 fontsize=11)
    return fig
