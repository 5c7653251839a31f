"""Stability regions of the sampled loop over two of ``k_x, k_I, Ts, T, gamma_ft`` and estimator parameters.

Each grid point is judged by the largest spectral radius over ``n_phases`` frozen lattice phases
of the one-sample map (:mod:`nanofb.estimators._loop_maps`, linearized on the lattice orbit), beside the
continuous-time region of the same law with ``xhat = x`` (the paper's analysis with the
feed-forward on; the frozen-phase Prandtl-Tomlinson condition without it). The boundary
``rho = 1`` is refined by bisection on the grid lines (:func:`nanofb.analysis._curves.bisect_curves`).
Points are grouped by the parameters that change the estimator or the plant's sampling (``Ts``,
``T``, ``gamma_ft``, the estimator's own), and batched over the gains and the phases in a group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .. import _schema
from .._params import Design, is_quantity, resolve_Ts
from ..estimators import (
    EstimatorChoice,
    FeedbackLaw,
    continuous_max_real,
    estimator_choice,
    frozen_maps,
    spectral_radius,
)
from ..html import result_html
from ..plot import plot_sampled_region
from ._curves import Curve, bisect_curves
from ._stability_region import _internal, _is_log

__all__ = ["SAMPLED_AXES", "SampledRegionResult", "sampled_region", "sampled_radius"]

#: Design parameters that may be axes of a sampled region, with units (estimator fields may be too):
#: the sampled axes of :mod:`nanofb._schema`.
SAMPLED_AXES: dict[str, str] = _schema.SAMPLED_AXES
_CHUNK_BYTES = 200e6
#: Units of the estimator fields, by the design key each one is (``controller.lowpass_tau`` is ``tau``).
_ESTIMATOR_UNITS = {field: _schema.FILE_UNITS[name] for field, name in (
    ("tau", "lowpass_tau"), ("design_phase", "kalman_design_phase"), ("disturbance", "kalman_disturbance"),
    ("D_xi", "D_xi"), ("D_eta", "D_eta"))}


def _est_fields(choice: EstimatorChoice) -> dict[str, Any]:
    return {f.name: getattr(choice, f.name) for f in fields(choice)}  # type: ignore[arg-type]


def sampled_radius(
    design: Design,
    choice: EstimatorChoice,
    feedforward: bool,
    points: dict[str, np.ndarray],
    *,
    Ts: float | None = None,
    n_phases: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Worst frozen-phase spectral radius and its phase at each of a set of parameter points.

    Parameters
    ----------
    design : Design
    choice : EstimatorChoice
    feedforward : bool
    points : dict of str to ndarray
        Equal-length 1-D arrays of ``k_x``, ``k_I``, ``Ts``, ``T``, ``gamma_ft`` or estimator fields.
    Ts : float, optional
        Sample period when it is not among ``points``.
    n_phases : int

    Returns
    -------
    radius, worst_phase : ndarray
    """
    n = len(next(iter(points.values())))
    theta = 2.0 * math.pi * np.arange(n_phases) / n_phases
    if design.plant.F_f2 == 0.0 and design.true_plant().F_f2 == 0.0:
        theta = np.zeros(1)
    est_names = set(_est_fields(choice))
    struct = [k for k in points if k not in ("k_x", "k_I")]
    radius = np.empty(n)
    worst = np.empty(n)
    keys = (
        np.stack([np.asarray(points[k], dtype=float) for k in struct], axis=-1)
        if struct
        else np.zeros((n, 0))
    )
    groups: dict[tuple, list[int]] = {}
    for i, row in enumerate(keys):
        groups.setdefault(tuple(row), []).append(i)
    law = FeedbackLaw(feedforward=feedforward)
    for key, idx in groups.items():
        vals = dict(zip(struct, key, strict=True))
        gains = {k: v for k, v in vals.items() if k in ("T", "gamma_ft")}
        d = design.with_gains(**gains) if gains else design
        ch = type(choice)(**{**_est_fields(choice), **{k: v for k, v in vals.items() if k in est_names}})
        ts = float(vals.get("Ts", resolve_Ts(d, Ts)))
        n_tot = ch.linear_model(d, Ts=ts, theta=0.0).n_states + 9
        per = max(1, int(_CHUNK_BYTES // (8.0 * n_tot * n_tot * theta.size * 4)))
        for start in range(0, len(idx), per):
            ii = np.asarray(idx[start : start + per])
            kx = np.asarray(points.get("k_x", np.full(n, d.controller.k_x)), dtype=float)[ii][:, None]
            kI = np.asarray(points.get("k_I", np.full(n, d.controller.k_I)), dtype=float)[ii][:, None]
            maps, _ = frozen_maps(
                d, ch, law, ts, np.broadcast_to(theta, (ii.size, theta.size)), k_x=kx, k_I=kI
            )
            r = spectral_radius(maps.M)
            radius[ii] = r.max(axis=-1)
            worst[ii] = theta[np.argmax(r, axis=-1)]
    return radius, worst


@dataclass(frozen=True)
class SampledRegionResult:
    """Sampled-data stability region (see :func:`sampled_region`).

    Attributes
    ----------
    design : Design
    estimator : str
    feedforward : bool
    x_name, y_name : str
    x, y : ndarray
    x_log, y_log : bool
    radius : ndarray
        ``(ny, nx)`` worst frozen-phase spectral radius.
    worst_phase : ndarray
        ``(ny, nx)`` its controller phase [rad].
    continuous_max_real : ndarray
        ``(ny, nx)`` largest real part [1/s] of the continuous counterpart over the phases.
    curves : tuple of Curve
        Bisected boundary ``rho = 1``.
    n_phases : int
    Ts : float
        Sample period where ``Ts`` is not an axis.
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design: Design
    estimator: str
    feedforward: bool
    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    x_log: bool
    y_log: bool
    radius: np.ndarray
    worst_phase: np.ndarray
    continuous_max_real: np.ndarray
    curves: tuple[Curve, ...]
    n_phases: int
    Ts: float
    design_point: tuple[float, float]

    @property
    def stable(self) -> np.ndarray:
        """``radius < 1``."""
        return self.radius < 1.0

    @property
    def continuous_stable(self) -> np.ndarray:
        """The continuous counterpart is stable."""
        return self.continuous_max_real < 0.0

    def unit(self, name: str) -> str:
        """Unit of an axis."""
        return SAMPLED_AXES.get(name) or _ESTIMATOR_UNITS.get(name, "1")

    def summary(self) -> dict[str, Any]:
        """Area fractions and the two sets' disagreement."""
        return {
            "sampled_stable_fraction": float(self.stable.mean()),
            "continuous_stable_fraction": float(self.continuous_stable.mean()),
            "continuous_only_fraction": float((self.continuous_stable & ~self.stable).mean()),
            "sampled_only_fraction": float((self.stable & ~self.continuous_stable).mean()),
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""

        def axis(name: str, a: np.ndarray, log: bool) -> dict[str, Any]:
            return {
                "name": name,
                "unit": self.unit(name),
                "min": float(a[0]),
                "max": float(a[-1]),
                "n": int(a.size),
                "log": log,
            }

        return {
            "design": self.design.name,
            "estimator": self.estimator,
            "feedforward": self.feedforward,
            "x": axis(self.x_name, self.x, self.x_log),
            "y": axis(self.y_name, self.y, self.y_log),
            "n_phases": self.n_phases,
            "design_point": list(self.design_point),
            "summary": self.summary(),
            "curves": [c.to_dict() for c in self.curves],
        }

    def plot(self, ax: Any = None) -> Any:
        """Sampled region, its boundary, and the continuous boundary beside it; returns the plot handle."""
        return plot_sampled_region(self, ax=ax)


def _boundary(
    design: Design, choice: EstimatorChoice, feedforward: bool, xn: str, xs: np.ndarray, yn: str,
    ys: np.ndarray, radius: np.ndarray, Ts: float, n_phases: int, iters: int,
) -> tuple[Curve, ...]:
    """The curves ``rho = 1`` of the sampled loop, bisected between the grid's cells."""
    x_log, y_log = _is_log(xs), _is_log(ys)

    def margin(xv: np.ndarray, yv: np.ndarray) -> np.ndarray:
        r, _ = sampled_radius(design, choice, feedforward, {xn: xv, yn: yv}, Ts=Ts, n_phases=n_phases)
        with np.errstate(divide="ignore"):
            return -np.log(r)

    with np.errstate(divide="ignore"):
        F = -np.log(radius)
    return tuple(
        bisect_curves(
            margin,
            xs,
            ys,
            F,
            log_x=x_log,
            log_y=y_log,
            label="sampled loop: rho = 1",
            kind="sampled",
            iters=iters,
        )
    )


def sampled_region(
    design: Design,
    *,
    estimator: str | EstimatorChoice = "paper",
    feedforward: bool = True,
    Ts: Any = None,
    n_phases: int = 8,
    refine: bool = True,
    iters: int = 40,
    **axes_and_params: Any,
) -> SampledRegionResult:
    """Stability region of the sampled loop over two parameters.

    Parameters
    ----------
    design : Design
    estimator : str or EstimatorChoice
        As :func:`nanofb.analysis.sampled_loop`.
    feedforward : bool
    Ts : float, 1-D array or None
        Sample period [s] (an array makes it an axis; default the design's).
    n_phases : int
        Frozen lattice phases per point.
    refine : bool
        Bisect the boundary on the grid lines (not for the ``paper`` estimator over ``Ts`` or
        ``T``, whose ``T/Ts`` must stay an integer).
    iters : int
        Bisection steps.
    **axes_and_params
        Exactly two 1-D increasing arrays among ``k_x, k_I, Ts, T, gamma_ft`` and the estimator's
        fields (e.g. ``tau``); scalars fix a parameter (estimator fields, or the gains).

    Returns
    -------
    SampledRegionResult
    """
    choice = estimator_choice(estimator)
    if Ts is not None and np.ndim(Ts) == 1:
        axes_and_params["Ts"], Ts = Ts, None
    est_names = set(_est_fields(choice))
    allowed = set(SAMPLED_AXES) | est_names
    unknown = set(axes_and_params) - allowed
    if unknown:
        raise TypeError(
            f"unknown parameter(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(allowed))}"
        )
    # pint quantities in the parameter's internal unit (Q_(1000, "mN/m") is 1 N/m), or refused
    axes_and_params = {k: (_internal(v, k) if is_quantity(v) else v) for k, v in axes_and_params.items()}
    arrays = {k: np.asarray(v, dtype=float) for k, v in axes_and_params.items() if np.ndim(v) == 1}
    fixed = {k: v for k, v in axes_and_params.items() if np.ndim(v) == 0}
    if len(arrays) != 2:
        raise ValueError(f"give exactly two parameters as 1-D arrays (the axes); got {sorted(arrays)}")
    for k, a in arrays.items():
        if a.size < 2 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
            raise ValueError(f"{k}: an axis must be a finite, strictly increasing 1-D array of >= 2 values")
    if "Ts" in fixed:
        Ts = float(fixed.pop("Ts"))
    gain_fixed = {k: float(v) for k, v in fixed.items() if k in _schema.REGION_AXES}
    est_fixed = {k: v for k, v in fixed.items() if k in est_names}
    if gain_fixed:
        design = design.with_gains(**gain_fixed)
    if est_fixed:
        choice = type(choice)(**{**_est_fields(choice), **est_fixed})
    (xn, xs), (yn, ys) = arrays.items()
    Ts0 = resolve_Ts(design, Ts)
    X, Y = np.meshgrid(xs, ys)
    pts = {xn: X.ravel(), yn: Y.ravel()}
    radius, worst = sampled_radius(design, choice, feedforward, pts, Ts=Ts0, n_phases=n_phases)
    radius, worst = radius.reshape(X.shape), worst.reshape(X.shape)
    theta = 2.0 * math.pi * np.arange(n_phases) / n_phases
    cgains = {name: grid[..., None] for name, grid in ((xn, X), (yn, Y)) if name in ("k_x", "k_I")}
    cmr = continuous_max_real(design, feedforward, theta, **cgains).max(axis=-1)
    cmr = np.broadcast_to(cmr, X.shape).copy()
    x_log, y_log = _is_log(xs), _is_log(ys)
    curves: tuple[Curve, ...] = ()
    integer_axes = choice.name == "paper" and ({xn, yn} & {"Ts", "T"})
    if refine and not integer_axes and np.any(radius < 1) and np.any(radius >= 1):
        curves = _boundary(design, choice, feedforward, xn, xs, yn, ys, radius, Ts0, n_phases, iters)
    v = {**design.values(), "Ts": Ts0, **_est_fields(choice)}
    dp = tuple(float(v[n]) if isinstance(v.get(n), int | float) else float("nan") for n in (xn, yn))
    return SampledRegionResult(
        design=design, estimator=choice.label(), feedforward=bool(feedforward), x_name=xn, y_name=yn,
        x=xs, y=ys, x_log=x_log, y_log=y_log, radius=radius, worst_phase=worst, continuous_max_real=cmr,
        curves=curves, n_phases=int(n_phases), Ts=Ts0, design_point=dp,
    )
