"""Stability regions over a grid of two of ``k_x, k_I, T, gamma_ft``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._inputs import GAIN_AXES
from .._params import UNITS, Design, DesignError, is_quantity
from .._ranges import check_ranges
from ..html import result_html
from ..plot import plot_region
from ..symbolic import (
    PHASE_MODELS,
    SYMBOLS,
    box_half_widths,
    error_system,
    first_order_stiffness,
    numeric_function,
    paper_bounds,
    resolve_phase,
    robust_hurwitz_min,
)
from ._curves import Curve, analytic_curves, bisect_curves
from ._floquet import floquet_spectral_radius, frozen_hurwitz_min
from ._monte_carlo import monte_carlo_robust
from ._statespace import scaled_eigvals

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["RegionResult", "FloquetRegion", "stability_region", "axis_values"]

_EIG_CHUNK = 100_000


def axis_values(lo: float, hi: float, n: int, *, log: bool = False) -> np.ndarray:
    """``n`` points from ``lo`` to ``hi``, linear or geometric."""
    if log:
        return np.geomspace(lo, hi, n)
    return np.linspace(lo, hi, n)


def _is_log(a: np.ndarray) -> bool:
    if a.size < 3 or np.any(a <= 0):
        return False
    d = np.diff(np.log(a))
    return bool(np.allclose(d, d[0], rtol=1e-6)) and not bool(np.allclose(np.diff(a), a[1] - a[0], rtol=1e-6))


def _internal(value: Any, key: str) -> np.ndarray:
    """``value`` as a float array in ``key``'s internal unit: a pint Quantity (scalar or array) is
    converted (``Q_(1000, "mN/m")`` is 1 N/m) or refused for a wrong dimension; a number is taken as
    already internal (the gains' internal units are SI: N/m, N/(m*s), s, 1/s)."""
    if not is_quantity(value):
        return np.asarray(value, dtype=float)
    if key not in UNITS:
        raise DesignError(key, f"takes a plain number (no internal unit known), got {value!r}")
    unit = UNITS[key]
    try:
        converted = value.to(unit)
    except Exception:  # pint.DimensionalityError (pint is imported only by the caller)
        raise DesignError(key, f"wrong dimension: {value:~} is {value.dimensionality}, expected "
                               f"{value._REGISTRY.Quantity(1, unit).dimensionality} (e.g. {unit})") from None
    return np.asarray(converted.magnitude, dtype=float)


def _parse_axes(given: dict[str, Any],
                axes: tuple[str, str] | None) -> tuple[str, np.ndarray, str, np.ndarray, dict]:
    arrays, fixed = {}, {}
    for k, v in given.items():
        if v is None:
            continue
        a = _internal(v, k)
        if a.ndim == 0:
            fixed[k] = float(a)
            continue
        if a.ndim != 1 or a.size < 2 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
            raise ValueError(f"{k}: an axis must be a finite, strictly increasing 1-D array of >= 2 values")
        GAIN_AXES[k].check(a)
        arrays[k] = a
    names = list(axes) if axes is not None else [k for k in GAIN_AXES if k in arrays]
    if len(names) != 2 or any(n not in arrays for n in names) or names[0] == names[1]:
        raise ValueError(f"give exactly two of {', '.join(GAIN_AXES)} as arrays (the axes); "
                         f"got {sorted(arrays)}")
    return names[0], arrays[names[0]], names[1], arrays[names[1]], fixed


@dataclass(frozen=True)
class FloquetRegion:
    """Floquet and frozen-time stability of the design's realization on a (coarser) grid.

    Attributes
    ----------
    x, y : ndarray
        Grid axes.
    radius : ndarray
        ``(ny, nx)`` largest multiplier modulus over one lattice period.
    frozen_stable : ndarray
        ``(ny, nx)`` stable for every frozen phase of the period.
    n_sub : int
    method : str
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray
    frozen_stable: np.ndarray
    n_sub: int
    method: str

    @property
    def stable(self) -> np.ndarray:
        """``radius < 1``."""
        return self.radius < 1.0


@dataclass(frozen=True)
class RegionResult:
    """Stability region of a design over two axes (see :func:`stability_region`).

    Attributes
    ----------
    design : Design
    x_name, y_name : str
    x, y : ndarray
        Axis values (``x`` columns, ``y`` rows of every mask).
    x_log, y_log : bool
    hurwitz_stable : ndarray
        Nominal system, derived Routh-Hurwitz conditions (closed form).
    eig_stable, max_real : ndarray
        Nominal system, batched eigenvalues of the scaled matrix [1/s].
    paper_robust : ndarray or None
        The paper's sufficient robust set (``Bounds of the uncertainties`` and
        ``Upper bound of kI``).
    robust : dict of str to ndarray
        Exact frozen-time robust set per phase model.
    robust_phase : str or None
        The phase model of the design (``"auto"`` resolved).
    curves : tuple of Curve
    monte_carlo : dict or None
        Sub-grid comparison of the exact robust set with Monte Carlo eigenvalues.
    floquet : FloquetRegion or None
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design: Design
    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    x_log: bool
    y_log: bool
    hurwitz_stable: np.ndarray
    eig_stable: np.ndarray
    max_real: np.ndarray
    paper_robust: np.ndarray | None = None
    robust: dict = field(default_factory=dict)
    robust_phase: str | None = None
    curves: tuple[Curve, ...] = ()
    monte_carlo: dict | None = None
    floquet: FloquetRegion | None = None

    @property
    def design_point(self) -> tuple[float, float]:
        """The design's own ``(x, y)``."""
        v = self.design.values()
        return float(v[self.x_name]), float(v[self.y_name])

    @property
    def agreement(self) -> float:
        """Fraction of grid points where eigenvalues and Routh-Hurwitz agree."""
        return float(np.mean(self.eig_stable == self.hurwitz_stable))

    def summary(self) -> dict[str, Any]:
        """Area fractions of each set and the status of the design point."""
        out: dict[str, Any] = {
            "nominal_stable_fraction": float(self.hurwitz_stable.mean()),
            "eig_agreement": self.agreement,
        }
        if self.paper_robust is not None:
            out["paper_robust_fraction"] = float(self.paper_robust.mean())
        for k, m in self.robust.items():
            out[f"robust_{k}_fraction"] = float(m.mean())
        if self.floquet is not None:
            out["floquet_stable_fraction"] = float(self.floquet.stable.mean())
            out["frozen_stable_fraction"] = float(self.floquet.frozen_stable.mean())
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: axes, summary, curves, Monte Carlo counts."""
        return {
            "design": self.design.name,
            "x": {"name": self.x_name, "unit": GAIN_AXES[self.x_name].unit, "min": float(self.x[0]),
                  "max": float(self.x[-1]), "n": int(self.x.size), "log": self.x_log},
            "y": {"name": self.y_name, "unit": GAIN_AXES[self.y_name].unit, "min": float(self.y[0]),
                  "max": float(self.y[-1]), "n": int(self.y.size), "log": self.y_log},
            "design_point": list(self.design_point),
            "robust_phase": self.robust_phase,
            "summary": self.summary(),
            "monte_carlo": self.monte_carlo,
            "curves": [c.to_dict() for c in self.curves],
        }

    def plot(self, ax: Axes | None = None) -> Any:
        """Draw the region (see :func:`nanofb.plot.plot_region`); returns the plot handle."""
        return plot_region(self, ax=ax)


def _fine(a: np.ndarray, log: bool, n: int = 801) -> np.ndarray:
    return axis_values(a[0], a[-1], n, log=log)


def _nominal(values: dict, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    es = error_system(False)
    gv = {**values, "theta": 0.0}
    shape = np.broadcast_shapes(X.shape, Y.shape)
    H = np.broadcast_to(es.hurwitz_numeric(gv), shape + (3,))
    gamma = np.broadcast_to(np.asarray(gv["gamma_ft"], dtype=float), shape)
    hurwitz = np.all(H > 0, axis=-1) & (gamma > 0)
    A = np.broadcast_to(es.A_numeric(gv), shape + (4, 4)).reshape(-1, 4, 4)
    max_real = np.empty(A.shape[0])
    for start in range(0, A.shape[0], _EIG_CHUNK):
        blk = A[start : start + _EIG_CHUNK]
        ev = scaled_eigvals(blk)
        max_real[start : start + _EIG_CHUNK] = ev.real.max(axis=-1)
    max_real = max_real.reshape(shape)
    return hurwitz, max_real < 0, max_real


def _robust_sets(
    design: Design, phase: str, grid: dict[str, Any], values: dict[str, float], xn: str, xs: np.ndarray,
    yn: str, ys: np.ndarray, x_log: bool, y_log: bool,
) -> tuple[str, dict[str, np.ndarray], list]:
    """The exact robust sets on the grid, per phase model (both when ``Da != 0``), and their edges.

    Returns the main phase model, the mask per model and the boundary curves.
    """
    unc = design.uncertainty
    main = resolve_phase(design, phase)
    masks: dict[str, np.ndarray] = {}
    curves: list = []
    models = PHASE_MODELS if unc.Da != 0 else (main,)
    half = box_half_widths(design)
    gamma_pos = np.broadcast_to(np.asarray(grid["gamma_ft"], dtype=float) > 0, (ys.size, xs.size))
    for model in models:
        H, _ = robust_hurwitz_min(grid, half, phase=model)
        masks[model] = np.all(H > 0, axis=-1) & gamma_pos
        scale = np.abs(H).reshape(-1, 3).max(axis=0) + np.finfo(float).tiny

        def margin(xv: np.ndarray, yv: np.ndarray, model: str = model,
                   scale: np.ndarray = scale) -> np.ndarray:
            h, _ = robust_hurwitz_min({**values, xn: xv, yn: yv}, half, phase=model)
            return (h / scale).min(axis=-1)

        kind = "robust" if model == main else f"robust-{model}"
        label = f"exact robust ({model} phases)"
        curves += bisect_curves(margin, xs, ys, (H / scale).min(axis=-1), log_x=x_log, log_y=y_log,
                                label=label, kind=kind)
    return main, masks, curves


def _floquet_region(design: Design, xn: str, xf: np.ndarray, yn: str, yf: np.ndarray, n_sub: int,
                    method: str, progress: bool | None) -> FloquetRegion:
    """Floquet spectral radius and frozen-time stability of the design's realization on a sub-grid."""
    values = design.values()
    Xf, Yf = np.meshgrid(xf, yf)
    radius = floquet_spectral_radius(design, n_sub=n_sub, method=method, progress=progress,
                                     **{xn: Xf, yn: Yf})
    gamma = np.broadcast_to(np.asarray({**values, xn: Xf, yn: Yf}["gamma_ft"], dtype=float), Xf.shape)
    frozen = np.all(frozen_hurwitz_min(design, **{xn: Xf, yn: Yf}) > 0, axis=-1) & (gamma > 0)
    return FloquetRegion(xf, yf, radius, frozen, int(n_sub), method)


def stability_region(
    design: Design, *, k_x: Any = None, k_I: Any = None, T: Any = None, gamma_ft: Any = None,
    axes: tuple[str, str] | None = None, robust: bool | None = None, phase: str = "auto",
    mc_samples: int = 200, mc_grid: int = 16, seed: int = 0, floquet: bool = False,
    floquet_grid: int = 60, n_sub: int = 32, floquet_method: str = "cf4", progress: bool | None = None,
) -> RegionResult:
    """Stability region of ``design`` over two of ``k_x, k_I, T, gamma_ft``.

    Parameters
    ----------
    design : Design
    k_x, k_I, T, gamma_ft : array_like or float, optional
        Exactly two are 1-D increasing arrays (the axes; x is the first in
        this order unless ``axes`` says otherwise); a float overrides the
        design's value.
    axes : (str, str), optional
        ``(x_name, y_name)``.
    robust : bool, optional
        Exact robust set over the uncertainty box (default: iff the design has
        an uncertainty section).
    phase : {"auto", "locked", "independent"}, optional
        Phase model of the robust set (see :func:`nanofb.analysis.robust_margin`).
        With ``Da != 0`` both models are computed; ``phase`` picks the main one.
    mc_samples, mc_grid, seed : int, optional
        Monte Carlo cross-check: samples per gain point on an ``mc_grid`` x
        ``mc_grid`` sub-grid (0 disables).
    floquet : bool, optional
        Also compute the Floquet and frozen-time regions of the design's
        realization (signed uncertainty) on a ``floquet_grid`` sub-grid.
    n_sub : int, optional
        Floquet sub-intervals per lattice period.
    floquet_method : {"cf4", "midpoint"}, optional
    progress : bool, optional
        tqdm bar for the Floquet region (default: on unless ``NANOFB_NO_PROGRESS``).

    Returns
    -------
    RegionResult

    Raises
    ------
    DesignError
        A parameter outside the plausible ranges of :data:`nanofb._ranges.RANGES`
        (there the state matrices overflow double precision).

    Examples
    --------
    >>> import numpy as np
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import stability_region
    >>> r = stability_region(PRESETS["paper-feedback"], k_x=np.linspace(0, 50, 20),
    ...                      k_I=np.geomspace(1e-2, 1e12, 30))
    >>> bool(r.agreement == 1.0)
    True
    """
    xn, xs, yn, ys, fixed = _parse_axes({"k_x": k_x, "k_I": k_I, "T": T, "gamma_ft": gamma_ft}, axes)
    design = design.with_gains(**fixed) if fixed else design
    check_ranges(design)
    x_log, y_log = _is_log(xs), _is_log(ys)
    values = design.values()
    X, Y = np.meshgrid(xs, ys)
    grid = {**values, xn: X, yn: Y}
    hurwitz, eig_ok, max_real = _nominal(grid, X, Y)

    es = error_system(False)
    labels = ("a2 = 0", "Routh-Hurwitz a1 a2 = a0 (= paper's kI without uncertainties)", "a0 = 0")
    exprs = dict(zip(labels, es.hurwitz, strict=True))
    exprs["gamma_ft = 0"] = SYMBOLS["gamma_ft"]
    y_range = (float(ys[0]), float(ys[-1]))
    curves = analytic_curves(exprs, values, xn, yn, _fine(xs, x_log), y_range, kind="nominal")

    unc = design.uncertainty
    robust = unc is not None if robust is None else bool(robust)
    paper = None
    masks: dict[str, np.ndarray] = {}
    main = None
    mc = None
    if unc is not None:
        pb = paper_bounds()
        stiff = first_order_stiffness()[0]
        f = numeric_function([stiff - pb["delta_x"], pb["F_f1_min"], pb["kI_max"] - SYMBOLS["k_I"]])
        pv = np.broadcast_to(f(grid), X.shape + (3,))
        positive = (np.broadcast_to(np.asarray(grid["k_I"], dtype=float), X.shape) > 0) & (
            np.broadcast_to(np.asarray(grid["gamma_ft"], dtype=float), X.shape) > 0)
        paper = np.all(pv > 0, axis=-1) & positive
        curves += analytic_curves({"paper's Upper bound of kI": pb["kI_max"] - SYMBOLS["k_I"],
                                   "paper's Bounds of the uncertainties": stiff - pb["delta_x"]},
                                  values, xn, yn, _fine(xs, x_log), y_range, kind="paper")
    if robust and unc is not None:
        main, masks, robust_curves = _robust_sets(design, phase, grid, values, xn, xs, yn, ys, x_log, y_log)
        curves += robust_curves
        if mc_samples > 0 and mc_grid > 0:
            mc = _monte_carlo(design, xn, xs, yn, ys, masks[main], mc_samples, mc_grid, seed, main)
    fl = None
    if floquet:
        fl = _floquet_region(design, xn, _fine(xs, x_log, min(floquet_grid, xs.size)), yn,
                             _fine(ys, y_log, min(floquet_grid, ys.size)), n_sub, floquet_method, progress)
    return RegionResult(design, xn, yn, xs, ys, x_log, y_log, hurwitz, eig_ok, max_real, paper, masks, main,
                        tuple(curves), mc, fl)


def _monte_carlo(design: Design, xn: str, xs: np.ndarray, yn: str, ys: np.ndarray, exact: np.ndarray,
                 n_samples: int, n_grid: int, seed: int, phase: str) -> dict[str, Any]:
    ix = np.unique(np.linspace(0, xs.size - 1, min(n_grid, xs.size)).round().astype(int))
    iy = np.unique(np.linspace(0, ys.size - 1, min(n_grid, ys.size)).round().astype(int))
    IX, IY = np.meshgrid(ix, iy)
    res = monte_carlo_robust(design, n_samples=n_samples, seed=seed, phase=phase,
                             **{xn: xs[IX], yn: ys[IY]})
    ex = exact[IY, IX]
    return {
        "n_points": int(ex.size),
        "n_samples": int(n_samples),
        "seed": int(seed),
        "phase": phase,
        "both_stable": int(np.sum(ex & res.stable)),
        "both_unstable": int(np.sum(~ex & ~res.stable)),
        "exact_stable_mc_unstable": int(np.sum(ex & ~res.stable)),
        "mc_stable_exact_unstable": int(np.sum(~ex & res.stable)),
        "x": xs[IX].ravel().tolist(),
        "y": ys[IY].ravel().tolist(),
        "mc_stable": res.stable.ravel().tolist(),
    }
