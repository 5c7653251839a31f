"""``tradeoff``: the best predicted ``sigma_x`` and stick-slip index against one limiting quantity.

Analysis only (the screen of :mod:`._screen` on the coarse grid of :func:`._limits.screen`). For
each value of the quantity and each estimator and feed-forward choice of the search box:

* ``sigma_x``: the lowest predicted ``sigma_x`` over the candidates that meet the items the noise
  does not change (a stable sampled loop with a lattice orbit, stick-slip index below the
  threshold when the spec forbids stick-slip, the hold ratio), with that candidate and its worst
  item ratio (``score < 1``: it meets every predicted item);
* ``slip_index``: the lowest predicted index over the stable candidates, with that candidate.

How each quantity enters:

* ``D_eta`` (or ``force_noise_asd``, ``D_eta = ASD**2/2``), ``D_xi`` (or ``temperature``,
  ``D_xi = 2 k_B T F_f1/v*``): one screen; the covariance is linear in the noise strengths for a
  fixed controller, ``sigma_x^2 = D_xi p_xi + D_eta p_eta`` (:class:`._screen.Prediction`), so every
  value is a closed form of the same predictions. The Kalman gain stays designed for the design's
  own noise; ``retune=True`` screens again at each value (the gain designed for that noise).
* ``Dk_c`` (relative, ``|Dk_c|/k_c``): one screen of the nominal plant; a candidate whose
  closed-form calibration limit (:func:`nanofb.symbolic.calibration_limits`, as
  :func:`._limits.calibration_limit` judges it) is below the value is ruled out.
* ``Ts``: one screen per value, of the coarse grid's candidates sampled at exactly that period
  (a candidate whose sampled-loop solve has no finite solution there is left out).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .._inputs import InputError
from .._params import Design, Spec, as_internal
from .._schema import K_B
from ..symbolic import calibration_limits
from ._limits import _COARSE_KX, SCAN_SITES, screen
from ._screen import (
    SCREEN_ESTIMATORS,
    Candidate,
    Prediction,
    SearchBox,
    candidates,
    predict,
    round_sig,
    search_box,
)
from ._tradeoff_result import QUANTITIES, Tradeoff, TradeoffPoint, ValidatedPoint, _Quantity

__all__ = ["tradeoff"]

_POINTS = 9
_DK_C_DEFAULT = (1e-5, 1e-1)  # |Dk_c|/k_c range for a design without a k_c error


def _values(q: _Quantity, name: str, design: Design, values: Iterable[Any] | None) -> tuple[float, ...]:
    if values is None:
        own = q.own(design)
        if own > 0:
            lo, hi = q.default_span
            return tuple(float(v) for v in own * np.logspace(-lo, hi, _POINTS))
        if name != "Dk_c":
            raise InputError("values", f"the design's {name} is 0: give the values to scan")
        return tuple(float(v) for v in np.logspace(*np.log10(_DK_C_DEFAULT), _POINTS))
    out = tuple(float(as_internal(v, q.unit, "values")) for v in values)
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise InputError("values", f"need finite {name} values > 0 [{q.unit}], got {list(values)!r}")
    return tuple(sorted(out))


def _at(design: Design, name: str, value: float) -> Design:
    """``design`` (nominal) with the noise quantity at ``value``."""
    p = design.plant
    if name in ("D_eta", "force_noise_asd"):
        D_eta = value if name == "D_eta" else value * value / 2.0
        return replace(design, plant=replace(p, D_eta=D_eta))
    D_xi = value if name == "D_xi" else 2.0 * K_B * value * p.F_f1 / design.motion.v_star
    return replace(design, plant=replace(p, D_xi=D_xi, temperature=None))


def _noise(name: str, value: float, design: Design) -> dict[str, float]:
    """The keyword of :meth:`Prediction.sigma_x` that puts the quantity at ``value``."""
    d = _at(design, name, value).plant
    return {"D_eta": d.D_eta} if name in ("D_eta", "force_noise_asd") else {"D_xi": d.D_xi}


def _kc_limits(design: Design, spec: Spec, preds: Sequence[Prediction]) -> dict[Candidate, float]:
    """Each candidate's closed-form ``|Dk_c|/k_c`` limit (cached per loop structure)."""
    base = design.values()
    travel, lim_m = SCAN_SITES * design.plant.a, spec.mean_error_limit(design)
    out: dict[Candidate, float] = {}
    for c in {p.candidate for p in preds}:
        vals = {**base, "k_x": c.k_x, "k_I": c.k_I, "Ts": c.Ts}
        out[c] = calibration_limits(vals, feedforward=c.feedforward, travel=travel, mean_error_max=lim_m,
                                    integral=c.k_I > 0).kc_rel
    return out


def _screen_at_Ts(design: Design, box: SearchBox, Ts: float) -> list[Prediction]:
    """The coarse grid of :func:`._limits.screen` sampled at ``Ts``; a candidate whose sampled-loop
    solve fails (``dlyap`` without a finite solution at extreme periods) is left out."""
    grid = tuple(v for v in _COARSE_KX if box.k_x[0] <= v <= box.k_x[1]) + (box.k_x[1],)
    out = []
    for c in candidates(design, replace(box, Ts=(round_sig(Ts),))):
        if c.k_x in grid:
            try:
                out.append(predict(design, c))
            except (np.linalg.LinAlgError, ValueError):
                continue
    return out


def _best(preds: Sequence[Prediction], spec: Spec, design: Design, est: str, ff: bool, value: float,
          noise: dict[str, float], ruled: set[Candidate]) -> TradeoffPoint:
    group = [p for p in preds if p.candidate.estimator == est and p.candidate.feedforward == ff]
    live = [p for p in group if p.stable and p.candidate not in ruled]
    ok = [p for p in live if max(v for k, v in p.ratios(spec, design, **noise).items()
                                 if k in ("hold", "stick_slip")) < 1.0]
    sig = min(ok, key=lambda p: p.sigma_x(**noise), default=None)
    slip = min(live, key=lambda p: p.slip_index, default=None)
    worst = "" if sig is None else max((r := sig.ratios(spec, design, **noise)), key=r.__getitem__)
    return TradeoffPoint(est, ff, value, sig.sigma_x(**noise) if sig else math.nan,
                         sig.score(spec, design, **noise) if sig else math.nan,
                         sig.candidate if sig else None, slip.slip_index if slip else math.nan,
                         slip.candidate if slip else None, len(group),
                         sum(p.candidate in ruled for p in group), worst)


def _validated(items: Any, name: str) -> tuple[ValidatedPoint, ...]:
    """Points of simulated designs (a :class:`DesignSearch` or a sequence of them)."""
    if items is None:
        return ()
    out = []
    for s in ([items] if hasattr(items, "validation") else list(items)):
        if s.validation is None:
            continue
        conds = {c.name: c for c in s.validation.check.conditions}
        sig = conds["sigma_x"].lhs * 1e9 if "sigma_x" in conds else math.nan  # upper bound, m -> nm
        idx = conds["no_stick_slip"].lhs if "no_stick_slip" in conds else math.nan
        c = s.design.controller
        pred = getattr(s.validation, "prediction", None)
        pred = math.nan if pred is None or pred.sigma_x_sampled is None else float(pred.sigma_x_sampled)
        out.append(ValidatedPoint(c.estimator, c.feedforward, QUANTITIES[name].own(s.design), float(sig),
                                  float(idx), bool(s.validated), pred))
    return tuple(out)


def tradeoff(design: Design, quantity: str = "D_eta", values: Iterable[Any] | None = None,
             spec: Spec | None = None, *, validated: Any = None,
             estimators: Sequence[str] = SCREEN_ESTIMATORS, feedforward: Sequence[bool] = (True, False),
             retune: bool = False, predictions: Sequence[Prediction] | None = None) -> Tradeoff:
    """The best predicted ``sigma_x`` and stick-slip index against a limiting quantity.

    Parameters
    ----------
    design : Design
        The plant (its nominal values); the controller is replaced by the screen's candidates.
    quantity : str
        One of :data:`QUANTITIES`: ``D_eta``, ``force_noise_asd``, ``D_xi``, ``temperature``,
        ``Dk_c`` (relative), ``Ts``.
    values : iterable of float or pint Quantity, optional
        In the quantity's unit (design-file units). Default 9 log-spaced values around the design's
        own (1e-3x to 1e3x; ``Ts`` 1e-2x to 1e2x; ``Dk_c`` 1e-5 to 0.1 when the design has none).
    spec : Spec, optional
        Default the design's own (or the default spec): its lines and the search box.
    validated : DesignSearch or sequence of them, optional
        Simulated designs to mark (measured ``sigma_x`` upper bound and index).
    estimators, feedforward : sequences
        The series (default the screen's: ``direct``, ``kalman``; on and off).
    retune : bool
        Noise quantities: screen again at each value (the Kalman gain designed for it).
    predictions : sequence of Prediction, optional
        A screen of this design, spec and box already done (``DesignSearch.limits.predictions``).

    Returns
    -------
    Tradeoff
    """
    if quantity not in QUANTITIES:
        raise InputError("quantity", f"unknown {quantity!r}; known: {', '.join(QUANTITIES)}")
    t0 = time.perf_counter()
    q = QUANTITIES[quantity]
    spec = spec or design.spec_or_default
    nominal = design.nominal()
    vals = _values(q, quantity, design, values)
    box = replace(search_box(design, spec), estimators=tuple(estimators), feedforward=tuple(feedforward))
    noise_q = quantity in ("D_eta", "force_noise_asd", "D_xi", "temperature")
    per_value = quantity == "Ts" or (noise_q and retune)
    preds: list[Prediction] = []
    if predictions and not all(p.D_xi == nominal.plant.D_xi and p.D_eta == nominal.plant.D_eta
                               for p in predictions):
        raise InputError("predictions", "screened on another plant's noise than the design's")
    if not per_value:
        preds = list(predictions) if predictions else screen(nominal, spec, box)
    kc = _kc_limits(nominal, spec, preds) if quantity == "Dk_c" else {}
    points = []
    for v in vals:
        d, noise, ruled = nominal, {}, set()
        if quantity == "Ts":
            preds = _screen_at_Ts(nominal, box, v)
        elif per_value:
            d = _at(nominal, quantity, v)
            preds = screen(d, spec, box)
        elif noise_q:
            noise = _noise(quantity, v, nominal)
        else:
            ruled = {c for c, lim in kc.items() if v > lim}
        points += [_best(preds, spec, d, est, ff, v, noise, ruled) for est in box.estimators
                   for ff in box.feedforward]
    points.sort(key=lambda p: (box.estimators.index(p.estimator), not p.feedforward, p.value))
    return Tradeoff(design=design.name, quantity=quantity, unit=q.unit, label=q.label,
                    own_value=q.own(design), values=vals, points=tuple(points),
                    sigma_x_max=spec.sigma_x_limit(design), stick_slip_threshold=spec.stick_slip_threshold,
                    validated=_validated(validated, quantity), seconds=time.perf_counter() - t0)
