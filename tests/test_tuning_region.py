"""Region panel: the cache answers only when the region cannot have changed; blitting is exact."""

from dataclasses import replace
from io import BytesIO

import numpy as np
import pytest

from nanofb import PRESETS, Uncertainty
from nanofb.analysis import stability_region
from nanofb.tuning import RegionCache, RegionGrid, region_panel
from nanofb.tuning._region_panel import region_symbols
from nanofb.tuning._view import RegionView

GRID = RegionGrid(n=13)


def _fresh(design, grid=GRID):
    return stability_region(design, **grid.axes(), axes=(grid.x, grid.y), robust=grid.robust,
                            mc_samples=0, progress=False)


def _same_region(a, b):
    for name in ("hurwitz_stable", "eig_stable", "max_real", "x", "y"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.paper_robust is None) == (b.paper_robust is None)
    if a.paper_robust is not None:
        assert np.array_equal(a.paper_robust, b.paper_robust)
    assert a.robust.keys() == b.robust.keys()
    for k in a.robust:
        assert np.array_equal(a.robust[k], b.robust[k])


def test_region_symbols_come_from_the_derived_expressions():
    names = region_symbols()
    assert {"k_x", "k_I", "gamma_ft", "k_c", "m", "F_f1", "F_f2", "a", "v_star", "Dk_c", "Da"} <= names
    # the filter window enters none of the linearized expressions, nor do the noises
    assert not names & {"T", "D_xi", "D_eta", "theta", "theta_p"}


@pytest.mark.parametrize("name", ["paper-feedback", "paper-uncertain"])
def test_cache_hits_return_the_region_a_fresh_computation_gives(name):
    cache = RegionCache()
    base = PRESETS[name]
    cache.region(base, GRID)
    moved = base.with_gains(k_x=37.0, k_I=123.0, T=0.02)
    hit = cache.region(moved, GRID)
    assert (cache.hits, cache.misses) == (1, 1)
    assert hit.design is moved and hit.design_point == (37.0, 123.0)
    _same_region(hit, _fresh(moved))


def test_cache_misses_when_the_region_can_change():
    cache = RegionCache(maxsize=2)
    base = PRESETS["paper-uncertain"]
    cache.region(base, GRID)
    for d in (base.with_gains(gamma_ft=3.0), replace(base, uncertainty=Uncertainty(Dk_c=0.2)),
              base.nominal(), replace(base, plant=replace(base.plant, F_f2=10.0))):
        misses = cache.misses
        r = cache.region(d, GRID)
        assert cache.misses == misses + 1
        _same_region(r, _fresh(d))
    assert len(cache) == 2
    other_grid = RegionGrid(n=13, x_range=(1.0, 10.0))
    cache.region(base, other_grid)
    assert cache.misses == 6


def test_region_panel_marks_the_design_point():
    import matplotlib.pyplot as plt

    cache = RegionCache()
    d = PRESETS["paper-uncertain"].with_gains(k_x=8.0, k_I=40.0)
    first = region_panel(d, grid=GRID, cache=cache)
    second = region_panel(d.with_gains(k_I=4.0), grid=GRID, cache=cache)
    assert not first.cached and second.cached
    x, y = second.handle.lines["design"][0].get_data()
    assert (x[0], y[0]) == (8.0, 4.0)
    assert second.handle.axes.get_xscale() == "log"
    for p in (first, second):
        plt.close(p.handle.figure)


def _pixels(png):
    from matplotlib.image import imread

    return imread(BytesIO(png), format="png")


def test_blitted_marker_equals_a_full_redraw():
    cache = RegionCache()
    d = PRESETS["paper-uncertain"]
    view = RegionView(GRID, cache)
    first = view.update(d.with_gains(k_x=2.0, k_I=1e3))
    moved = d.with_gains(k_x=50.0, k_I=1e5)
    png = view.update(moved)
    assert (view.redraws, view.blits) == (1, 1)
    assert view.region.design_point == (50.0, 1e5)
    full = RegionView(GRID, cache).update(moved)
    a, b = _pixels(png), _pixels(full)
    assert a.shape == b.shape and np.array_equal(a, b)
    # and the marker really moved: the image differs from the first point's
    assert not np.array_equal(a, _pixels(first))


def test_grid_validation():
    with pytest.raises(ValueError):
        RegionGrid(x="k_x", y="k_x")
    with pytest.raises(ValueError):
        RegionGrid(x_range=(0.0, 1.0))
    with pytest.raises(ValueError):
        RegionGrid(n=2)
    with pytest.raises(ValueError):
        RegionCache(maxsize=0)
    lin = RegionGrid(x="T", y="gamma_ft", x_range=(0.0, 1.0), y_range=(0.0, 2.0), n=5, log=False)
    assert np.allclose(lin.axes()["T"], [0, 0.25, 0.5, 0.75, 1.0])
