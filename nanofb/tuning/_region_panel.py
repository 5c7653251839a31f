"""Stability-region panel of the tuner, with a cache so that moving the design point is instant.

The region over two axes (default ``k_x`` and ``k_I``) does not depend on the
values of those two axes, and it depends on the other parameters only through
the symbols of the expressions :func:`nanofb.analysis.stability_region`
evaluates (the nominal and uncertain error-system matrices and Hurwitz
conditions, the paper's bounds). The cache key is therefore the values of
exactly those symbols, less the two axes, plus the uncertainty half-widths: a
gain change along the axes re-uses the stored region and only moves the
marker, and so does a change of a parameter the region cannot depend on (the
filter window ``T`` enters none of those expressions).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .._inputs import GAIN_AXES
from .._params import Design
from ..analysis import RegionResult, stability_region
from ..plot import PlotHandle
from ..symbolic import error_system, first_order_stiffness, numeric_function, paper_bounds

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["RegionGrid", "RegionCache", "RegionPanel", "region_panel", "region_key", "region_symbols"]


@dataclass(frozen=True)
class RegionGrid:
    """Axes of the tuner's region panel.

    Parameters
    ----------
    x, y : str
        Two of ``k_x, k_I, T, gamma_ft``.
    x_range, y_range : (float, float)
        Axis limits (internal units = SI for the gains).
    n : int
        Points per axis (the widget default, 41, keeps a robust region under 1 s).
    log : bool
        Geometric axes (both limits must be > 0).
    robust : bool or None
        Exact robust set (default: iff the design has an uncertainty section).
    mc_samples : int
        Monte Carlo samples per sub-grid point (0: off, the widget default).
    """

    x: str = "k_x"
    y: str = "k_I"
    x_range: tuple[float, float] = (GAIN_AXES["k_x"].lo, GAIN_AXES["k_x"].hi)
    y_range: tuple[float, float] = (GAIN_AXES["k_I"].lo, GAIN_AXES["k_I"].hi)
    n: int = 41
    log: bool = True
    robust: bool | None = None
    mc_samples: int = 0

    def __post_init__(self) -> None:
        if self.x not in GAIN_AXES or self.y not in GAIN_AXES or self.x == self.y:
            raise ValueError(f"x and y must be two different names of {tuple(GAIN_AXES)}, "
                             f"got {self.x!r}, {self.y!r}")
        for name, (lo, hi) in (("x_range", self.x_range), ("y_range", self.y_range)):
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi) or (self.log and lo <= 0):
                raise ValueError(f"{name}: need finite lo < hi (lo > 0 on log axes), got {(lo, hi)!r}")
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 3:
            raise ValueError(f"n must be an integer >= 3, got {self.n!r}")
        if self.mc_samples < 0:
            raise ValueError(f"mc_samples must be >= 0, got {self.mc_samples!r}")

    def axes(self) -> dict[str, np.ndarray]:
        """The two axis arrays by parameter name."""
        make = np.geomspace if self.log else np.linspace
        return {self.x: make(*self.x_range, self.n), self.y: make(*self.y_range, self.n)}


@lru_cache(maxsize=1)
def region_symbols() -> frozenset[str]:
    """Names of every parameter the region computation reads (from the derived expressions)."""
    names: set[str] = set()
    for unc in (False, True):
        es = error_system(unc)
        names |= set(numeric_function(es.A).arg_names)
        names |= set(numeric_function(list(es.hurwitz)).arg_names)
    pb = paper_bounds()
    names |= set(numeric_function(list(pb.values())).arg_names)
    names |= set(numeric_function(first_order_stiffness()[0]).arg_names)
    return frozenset(names - {"theta", "theta_p"})


def region_key(design: Design, grid: RegionGrid) -> tuple:
    """Cache key of the region of ``design`` on ``grid`` (see the module notes)."""
    values = design.values()
    used = sorted(region_symbols() - {grid.x, grid.y})
    unc = design.uncertainty
    return (grid, unc is not None, tuple((k, values[k]) for k in used))


class RegionCache:
    """Least-recently-used store of regions by :func:`region_key` (``maxsize`` entries).

    Attributes
    ----------
    hits, misses : int
        Lookups answered from the store / computed.
    """

    def __init__(self, maxsize: int = 8):
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize!r}")
        self.maxsize = int(maxsize)
        self._store: OrderedDict[tuple, RegionResult] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._store)

    def region(self, design: Design, grid: RegionGrid) -> RegionResult:
        """The :class:`~nanofb.analysis.RegionResult` of ``design`` on ``grid``, marking its point."""
        key = region_key(design, grid)
        if key in self._store:
            self.hits += 1
            self._store.move_to_end(key)
            return replace(self._store[key], design=design)
        self.misses += 1
        result = stability_region(design, **grid.axes(), axes=(grid.x, grid.y), robust=grid.robust,
                                  mc_samples=grid.mc_samples, progress=False)
        self._store[key] = result
        if len(self._store) > self.maxsize:
            self._store.popitem(last=False)
        return result


_DEFAULT_CACHE = RegionCache()


@dataclass
class RegionPanel:
    """What :func:`region_panel` drew.

    Attributes
    ----------
    region : RegionResult
        With ``design`` set to the design shown (its point is the marker).
    handle : PlotHandle
        From :meth:`RegionResult.plot`.
    cached : bool
        Whether the region came from the cache (only the marker was recomputed).
    """

    region: RegionResult
    handle: PlotHandle
    cached: bool


def region_panel(design: Design, *, grid: RegionGrid | None = None, cache: RegionCache | None = None,
                 ax: Axes | None = None) -> RegionPanel:
    """Draw the stability region of ``design`` with its design point.

    Parameters
    ----------
    design : Design
    grid : RegionGrid, optional
        Axes (default ``RegionGrid()``: ``k_x`` x ``k_I``, log, 41 x 41).
    cache : RegionCache, optional
        Where regions are stored (default: a module-level cache).
    ax : matplotlib Axes, optional

    Returns
    -------
    RegionPanel
    """
    grid = grid or RegionGrid()
    cache = _DEFAULT_CACHE if cache is None else cache
    hits = cache.hits
    region = cache.region(design, grid)
    return RegionPanel(region, region.plot(ax=ax), cache.hits > hits)
