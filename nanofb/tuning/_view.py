"""Figures of the tuner's panels that redraw only what changed.

:class:`RegionView` redraws the whole region only when the region itself
changes (a different cache key); when only the design point moves it restores
the saved background and draws the marker on it (blitting), which takes a few
milliseconds instead of a full draw of filled contours and a legend.
:class:`PoleView` keeps its axes (a decade span with two decades of head room
below the slowest pole) while the poles stay inside them, and blits the pole
markers and the title.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._params import Design
from ._figure import canvas_png, new_figure
from ._poles import PoleMap
from ._region_panel import RegionCache, RegionGrid, region_key

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["RegionView", "PoleView"]


class RegionView:
    """The region panel as a PNG, with the design point blitted onto a cached background.

    Parameters
    ----------
    grid : RegionGrid
    cache : RegionCache
    size : (float, float), optional
        Figure size [in].
    dpi : int, optional

    Attributes
    ----------
    region : RegionResult or None
        The region last drawn (its design is the one last shown).
    redraws, blits : int
        Full draws and marker-only updates so far.
    """

    def __init__(self, grid: RegionGrid, cache: RegionCache, *, size: tuple[float, float] = (8.0, 4.4),
                 dpi: int = 80):
        # matplotlib is slow to import: only when drawing
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.grid, self.cache = grid, cache
        self.fig = new_figure(*size)
        self.fig.set_dpi(dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.region: Any = None
        self.redraws = 0
        self.blits = 0
        self._key: tuple | None = None
        self._background: Any = None
        self._marker: Any = None
        self._ax: Axes | None = None

    def update(self, design: Design) -> bytes:
        """Show ``design``'s region and point; returns the PNG bytes."""
        region = self.cache.region(design, self.grid)
        key = (region_key(design, self.grid), design.name)
        if key != self._key:
            self.fig.clf()
            ax = self.fig.add_subplot()
            self.fig.subplots_adjust(left=0.1, right=0.6, bottom=0.13, top=0.92)
            handle = region.plot(ax=ax)
            (marker,) = handle.lines["design"]
            marker.set_animated(True)
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
            self._key, self._marker, self._ax = key, marker, ax
            self.redraws += 1
        else:
            x, y = region.design_point
            self._marker.set_data([x], [y])
            self.blits += 1
        self.canvas.restore_region(self._background)
        self._ax.draw_artist(self._marker)
        self.region = region
        return canvas_png(self.canvas)


class PoleView:
    """The pole map as a PNG; axes kept while the poles fit, markers and title blitted.

    Attributes
    ----------
    redraws, blits : int
    span : (int, int) or None
        Decade exponents of the current axes.
    """

    def __init__(self, *, size: tuple[float, float] = (5.6, 4.2), dpi: int = 80, headroom: int = 2):
        # matplotlib is slow to import: only when drawing
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.fig = new_figure(*size)
        self.fig.set_dpi(dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.headroom = int(headroom)
        self.span: tuple[int, int] | None = None
        self.redraws = 0
        self.blits = 0
        self._layout: tuple | None = None
        self._artists: dict[str, Any] = {}
        self._background: Any = None

    def _fits(self, poles: PoleMap) -> bool:
        if self.span is None:
            return False
        lo, hi = poles.span()
        return lo >= self.span[0] and hi <= self.span[1]

    def update(self, poles: PoleMap) -> bytes:
        """Show ``poles``; returns the PNG bytes."""
        layout = (poles.frozen is not None, poles.frozen.shape if poles.frozen is not None else None)
        if layout != self._layout or not self._fits(poles):
            lo, hi = poles.span()
            self.span = (lo - self.headroom, hi)
            self.fig.clf()
            ax = self.fig.add_subplot()
            self.fig.subplots_adjust(left=0.16, right=0.97, bottom=0.14, top=0.9)
            h = poles.plot(ax=ax, span=self.span)
            self._artists = {k: v[0] for k, v in h.lines.items() if k in ("nominal", "frozen", "title")}
            for a in self._artists.values():
                a.set_animated(True)
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
            self._layout = layout
            self.redraws += 1
        else:
            nom = self._artists["nominal"]
            nom.set_data(poles.nominal.real, poles.nominal.imag)
            nom.set_color("tab:green" if poles.nominal.real.max() < 0 else "tab:red")
            if "frozen" in self._artists:
                self._artists["frozen"].set_data(poles.frozen.real.ravel(), poles.frozen.imag.ravel())
            self._artists["title"].set_text(poles.title())
            self.blits += 1
        self.canvas.restore_region(self._background)
        ax = self.fig.axes[0]
        for a in self._artists.values():
            ax.draw_artist(a)
        return canvas_png(self.canvas)
