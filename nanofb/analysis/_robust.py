"""Exact frozen-time robust stability over the uncertainty box and the lattice phases.

The frozen-time error system is stable iff ``gamma_ft > 0`` and the three
Hurwitz conditions of its cubic, ``h = (a2, a1 - a0/a2, a0)`` (from
:attr:`nanofb.symbolic.ErrorSystem.hurwitz`), are positive. Their exact minimum
over the box ``|D| <= |D_design|`` and over the phases is attained on a finite
set of scenarios, because of the structure of the derived cubic:

* ``m v* a2 = F_f1'`` and ``m a0 = kappa k_I`` are affine in one uncertainty each;
* ``m a1 = kappa (k_c + k_x) - kappa F_f2 (2 pi/a) cos(theta) + beta cos(theta_p)``
  with ``kappa = 1 + Dk_c/k_c`` and ``beta = 2 pi F_f2'/a'``. For fixed phases and
  fixed ``F_f1'``, ``a1 - a0/a2`` is affine in ``(kappa, beta)``; its minimum over
  any set of phases is therefore concave in ``(kappa, beta)``, and a concave
  function on the rectangle that the box maps onto attains its minimum at a
  corner, i.e. at a vertex of the box. ``a1 - a0/a2`` is affine in ``1/F_f1'``,
  so the worst ``DF_f1`` is an end point too.
* phases, ``"locked"`` model (``theta_p = theta + phi``, ``|phi| <= |Dphi|``): for a
  fixed vertex and ``phi``, ``h`` is ``c0 + c1 cos(theta) + s1 sin(theta)``; four
  phases give ``c0, c1, s1`` and the minimum ``c0 - hypot(c1, s1)`` exactly. The
  worst ``phi`` is ``0`` or ``+-min(|Dphi|, pi)`` (``|p + r exp(i phi)|`` is largest
  at an end of the interval or at 0).
* phases, ``"independent"`` model (every pair ``theta, theta_p``: the long-travel
  case where ``Da != 0`` sweeps the relative phase): ``h`` is affine in
  ``cos(theta), cos(theta_p)``, so the four corners ``theta, theta_p in {0, pi}``
  give the exact minimum.

Uncertainties that do not enter ``A`` (``DF_f0``, ``Dv_1``: they shift only the
drift ``w0``) do not affect stability. The structure is re-checked numerically
on every call (:class:`StructureError` if the derived expressions ever stop
having it). See ``docs/analysis.md``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._params import Design

__all__ = [
    "PHASE_MODELS",
    "StructureError",
    "RobustMargin",
    "resolve_phase",
    "robust_hurwitz_min",
    "robust_margin",
    "uncertainty_scale_margin",
]

PHASE_MODELS = ("locked", "independent")
_STRUCT_RTOL = 1e-7
_CHUNK = 2048


class StructureError(ArithmeticError):
    """The derived Hurwitz expressions lack the structure the exact method relies on."""


def resolve_phase(design: Design, phase: str) -> str:
    """``"auto"`` -> ``"independent"`` if the design has a lattice mismatch ``Da``, else ``"locked"``."""
    if phase == "auto":
        unc = design.uncertainty
        return "independent" if unc is not None and unc.Da != 0 else "locked"
    if phase not in PHASE_MODELS:
        raise ValueError(f"phase must be 'auto' or one of {PHASE_MODELS}, got {phase!r}")
    return phase


def _uncertain_es() -> Any:
    from ..symbolic import error_system

    return error_system(True)


def _box_keys(es: Any, half: Mapping[str, float]) -> list[str]:
    from ..symbolic import numeric_function

    used = set(numeric_function(list(es.hurwitz)).arg_names)
    return [k for k in ("Dk_c", "DF_f1", "DF_f2", "Da") if k in used and half.get(k, 0.0) != 0.0]


def _vertices(keys: list[str], half: Mapping[str, float]) -> np.ndarray:
    if not keys:
        return np.zeros((1, 0))
    return np.array(list(itertools.product(*[(-abs(half[k]), abs(half[k])) for k in keys])))


def _phase_grid(phase: str, dphi: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_p) sample arrays, shape (n_phi, 4) for locked, (1, 5) for independent.

    For ``"locked"`` the offsets ``theta_p - theta`` are ``0, +-|Dphi|`` (not yet
    clipped to ``pi``; see :func:`_clip_phi`).
    """
    if phase == "locked":
        big = abs(dphi)
        phis = np.array([0.0]) if big == 0 else np.array([-big, 0.0, big])
        th = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])
        return np.broadcast_to(th, (phis.size, 4)), th[None, :] + phis[:, None]
    th = np.array([[0.0, 0.0, math.pi, math.pi, 0.5 * math.pi]])
    thp = np.array([[0.0, math.pi, 0.0, math.pi, 0.5 * math.pi]])
    return th, thp


def _clip_phi(phi: np.ndarray) -> np.ndarray:
    """Worst offset in ``[-|phi|, |phi|]`` is at most ``pi`` away (``|p + r e^{i phi}|`` peaks there)."""
    return np.sign(phi) * np.minimum(np.abs(phi), math.pi)


def _min_over_phase(h: np.ndarray, phase: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact min over phases of samples ``h (..., n_phi, n_samples)``; also argmin info and residual."""
    if phase == "locked":
        h0, h1, h2, h3 = (h[..., i] for i in range(4))
        c0 = 0.25 * (h0 + h1 + h2 + h3)
        c1, s1 = 0.5 * (h0 - h2), 0.5 * (h1 - h3)
        resid = np.abs((h0 + h2) - (h1 + h3))
        low = c0 - np.hypot(c1, s1)
        theta = np.arctan2(-s1, -c1)
    else:
        corners = h[..., :4]
        low = corners.min(axis=-1)
        theta = corners.argmin(axis=-1).astype(float)  # corner index
        resid = np.maximum(np.abs(h[..., 0] + h[..., 3] - h[..., 1] - h[..., 2]),
                           np.abs(h[..., 4] - corners.mean(axis=-1)))
    scale = np.max(np.abs(h), axis=-1) + np.finfo(float).tiny
    return low, theta, float(np.max(resid / scale, initial=0.0))


def robust_hurwitz_min(
    values: Mapping[str, Any], half: Mapping[str, float], *, phase: str, with_witness: bool = False,
    reduce: bool = True, factor: Any = None,
) -> tuple[np.ndarray, dict | None]:
    """Exact minimum of each Hurwitz condition over the box and the phases.

    Parameters
    ----------
    values : mapping
        Nominal parameters (:meth:`Design.values`); the gains ``k_x, k_I, T,
        gamma_ft`` may be arrays of a common batch shape ``B``. Uncertainty
        entries are ignored.
    half : mapping
        Half-widths ``|D|`` of the box by uncertainty name (``Dphi`` included).
    phase : {"locked", "independent"}
    with_witness : bool, optional
        Also return, for a scalar batch, the worst scenario of the binding condition.
    reduce : bool, optional
        ``False``: return the minimum over the phases per scenario (vertex and
        ``phi``), shape ``B + (3, n_scenarios)``.
    factor : array_like, optional
        Box scale factor ``rho`` (the box is ``rho |D|``), broadcast with the
        batch; default 1.

    Returns
    -------
    hmin : ndarray
        ``B + (3,)``: minima of ``(a2, a1 - a0/a2, a0)`` [internal units].
    witness : dict or None
        ``{"condition": i, "uncertainty": {...}, "theta": .., "theta_p": ..}``.

    Raises
    ------
    StructureError
        If the phase dependence is not of the form the method needs.
    """
    es = _uncertain_es()
    keys = _box_keys(es, half)
    verts = _vertices(keys, half)  # (V, k)
    th, thp = _phase_grid(phase, half.get("Dphi", 0.0))  # (F, S)
    gains = ("k_x", "k_I", "T", "gamma_ft")
    base = {k: np.asarray(v, dtype=float) for k, v in values.items() if not isinstance(v, str)}
    for k in ("Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi"):
        base[k] = np.zeros(())
    rho = np.asarray(1.0 if factor is None else factor, dtype=float)
    batch = np.broadcast_shapes(rho.shape, *(base[k].shape for k in gains))
    flat = {k: (np.broadcast_to(base[k], batch).reshape(-1) if k in gains else base[k]) for k in base}
    rho = np.broadcast_to(rho, batch).reshape(-1)
    n = int(np.prod(batch, dtype=int))
    n_scen = verts.shape[0] * th.shape[0]
    out = np.empty((n, 3, n_scen))
    worst_resid = 0.0
    witness = None
    for start in range(0, n, _CHUNK):
        sl = slice(start, min(n, start + _CHUNK))
        b = sl.stop - sl.start
        vals = {k: (v[sl][:, None, None, None] if k in gains else v) for k, v in flat.items()}
        r = rho[sl][:, None, None, None]
        for j, k in enumerate(keys):
            vals[k] = r * verts[:, j][None, :, None, None]
        vals["theta"] = th[None, None]
        vals["theta_p"] = th[None, None] + _clip_phi(r * (thp - th)[None, None]) if phase == "locked" else thp
        h = es.hurwitz_numeric(vals)
        h = np.broadcast_to(h, (b, verts.shape[0]) + th.shape + (3,))
        h = np.moveaxis(h, -1, 1)  # (b, 3, V, F, S)
        low, argth, resid = _min_over_phase(h, phase)  # (b, 3, V, F)
        worst_resid = max(worst_resid, resid)
        out[sl] = low.reshape(b, 3, -1)
        if with_witness and n == 1:
            witness = _witness(out[0], argth[0], keys, verts, th, thp, phase)
    if worst_resid > _STRUCT_RTOL:
        raise StructureError(f"Hurwitz conditions not of the assumed phase form (residual {worst_resid:.2e})")
    out = out.reshape(batch + (3, n_scen))
    return (out.min(axis=-1) if reduce else out), witness


def _witness(low: np.ndarray, argth: np.ndarray, keys, verts, th, thp, phase) -> dict:
    scale = np.max(np.abs(low), axis=-1) + np.finfo(float).tiny
    cond = int(np.argmin(low.min(axis=-1) / scale))
    idx = int(np.argmin(low[cond]))
    v, f = np.unravel_index(idx, argth.shape[1:])
    unc = {k: 0.0 for k in ("Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi")}
    unc.update({k: float(verts[v, j]) for j, k in enumerate(keys)})
    if phase == "locked":
        theta = float(np.mod(argth[cond, v, f], 2 * math.pi))
        unc["Dphi"] = float(_clip_phi(thp[f, 0] - th[f, 0]))
        theta_p = theta + unc["Dphi"]
    else:
        corner = int(argth[cond, v, f])
        theta, theta_p = float(th[0, corner]), float(thp[0, corner])
    return {"condition": cond, "uncertainty": unc, "theta": theta, "theta_p": theta_p, "phase": phase}


def _half(design: Design, factor: float = 1.0) -> dict[str, float]:
    unc = design.uncertainty
    if unc is None:
        return {}
    keys = ("Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi")
    return {k: factor * abs(getattr(unc, k)) for k in keys}


@dataclass(frozen=True)
class RobustMargin:
    """Exact frozen-time robust stability of one design.

    Attributes
    ----------
    stable : bool
        Stable for every parameter in the box and every phase of the model.
    hurwitz_min : tuple of float
        Minima of ``(a2, a1 - a0/a2, a0)`` [1/s, 1/s**2, 1/s**3].
    kI_max : float
        Largest robustly stable ``k_I`` at this ``k_x`` [nN/(nm s)] (``nan`` if none).
    delta_x : float
        Exact worst-case loss of ``m a1`` below ``k_c + k_x`` [nN/nm].
    scale_margin : float
        Largest factor on every ``|D|`` that keeps robust stability (``inf``: unbounded).
    witness : dict
        Worst scenario (uncertainty values, ``theta``, ``theta_p``).
    phase : str
    exact : bool
        Always ``True`` (the method is exact; see module notes).
    """

    stable: bool
    hurwitz_min: tuple[float, float, float]
    kI_max: float
    delta_x: float
    scale_margin: float
    witness: dict = field(repr=False)
    phase: str = "locked"
    exact: bool = True


def _a1_min(values: Mapping[str, Any], half: Mapping[str, float], phase: str) -> float:
    """Exact min of ``m a1`` over the box and phases (same scenario argument)."""
    es = _uncertain_es()
    keys = [k for k in ("Dk_c", "DF_f2", "Da") if half.get(k, 0.0) != 0.0]
    verts = _vertices(keys, half)
    th, thp = _phase_grid(phase, half.get("Dphi", 0.0))
    vals = {k: np.asarray(v, dtype=float) for k, v in values.items()}
    for k in ("Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi"):
        vals[k] = 0.0
    for j, k in enumerate(keys):
        vals[k] = verts[:, j][:, None, None]
    vals["theta"] = th[None]
    vals["theta_p"] = th[None] + _clip_phi(thp - th)[None] if phase == "locked" else thp[None]
    a1 = es.cubic_numeric(vals)[..., 2] * float(values["m"])
    low, _, resid = _min_over_phase(a1, phase)
    if resid > _STRUCT_RTOL:
        raise StructureError(f"a1 is not of the assumed phase form (residual {resid:.2e})")
    return float(low.min())


def robust_margin(design: Design, *, phase: str = "auto", scale: bool = True) -> RobustMargin:
    """Exact frozen-time robust stability margin of ``design``.

    Parameters
    ----------
    design : Design
        With an uncertainty section (without one the nominal system is analysed).
    phase : {"auto", "locked", "independent"}, optional
        Phase model; ``"auto"`` is ``"independent"`` when ``Da != 0``.
    scale : bool, optional
        Also compute :attr:`RobustMargin.scale_margin` (bisection).

    Returns
    -------
    RobustMargin

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import robust_margin
    >>> robust_margin(PRESETS["paper-uncertain"]).stable
    False
    """
    phase = resolve_phase(design, phase)
    values = design.values()
    half = _half(design)
    hmin, witness = robust_hurwitz_min(values, half, phase=phase, with_witness=True)
    stable = bool(np.all(hmin > 0) and values["gamma_ft"] > 0)
    # a1 - a0/a2 = c(scenario, theta) - k_I d(scenario): the phase minimum per scenario
    # is affine in k_I, so each scenario's root is exact and kI_max is their minimum
    low0, _ = robust_hurwitz_min({**values, "k_I": 0.0}, half, phase=phase, reduce=False)
    kI_max = math.nan
    if np.all(low0[1] > 0) and np.all(low0[0] > 0):
        # second point near the roots so that the slope does not suffer cancellation
        low1, _ = robust_hurwitz_min({**values, "k_I": 1.0}, half, phase=phase, reduce=False)
        k_ref = float(np.median(-low0[1] / np.minimum(low1[1] - low0[1], -np.finfo(float).tiny)))
        lowr, _ = robust_hurwitz_min({**values, "k_I": k_ref}, half, phase=phase, reduce=False)
        slope = (lowr[1] - low0[1]) / k_ref
        if np.all(slope < 0):
            kI_max = float(np.min(-low0[1] / slope))
    delta_x = values["k_c"] + values["k_x"] - _a1_min(values, half, phase)
    rho = uncertainty_scale_margin(design, phase=phase) if scale else math.nan
    return RobustMargin(stable, tuple(float(x) for x in hmin), kI_max, float(delta_x), rho,
                        witness or {}, phase)


def _validity_limit(design: Design) -> float:
    """Largest box factor keeping ``k_c', F_f1', a'`` positive."""
    p, unc = design.plant, design.uncertainty
    lim = math.inf
    for nom, d in ((p.k_c, unc.Dk_c), (p.F_f1, unc.DF_f1), (p.a, unc.Da)):
        if d != 0:
            lim = min(lim, nom / abs(d))
    return lim


def uncertainty_scale_margin(design: Design, *, phase: str = "auto", rtol: float = 1e-9) -> float:
    """Largest ``rho`` such that the box ``rho |D|`` is robustly stable (bisection, exact test).

    Returns ``0`` if the nominal design is unstable and ``inf`` if no uncertainty
    that enters the state matrix is present. When robust stability holds up to
    the factor at which a true parameter (``k_c, F_f1, a``) would reach zero,
    that factor is returned.
    """
    if design.uncertainty is None:
        return math.inf
    phase = resolve_phase(design, phase)
    values = design.values()
    gamma_ok = values["gamma_ft"] > 0

    def ok(rho: float) -> bool:
        h, _ = robust_hurwitz_min(values, _half(design, rho), phase=phase)
        return bool(gamma_ok and np.all(h > 0))

    if not ok(0.0):
        return 0.0
    es = _uncertain_es()
    if not _box_keys(es, _half(design)) and design.uncertainty.Dphi == 0:
        return math.inf
    hi_cap = _validity_limit(design)
    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, 2.0 * hi
        if hi >= hi_cap or hi > 1e12:
            hi = min(hi, hi_cap)
            if ok(hi * (1 - 1e-12)):
                return hi
            break
    while hi - lo > rtol * hi and hi > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo if hi > 1e-12 else 0.0
