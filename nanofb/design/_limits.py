"""``spec_limits``: which plant property or hardware limit keeps a spec from being met, and by how much.

Analysis only (no simulation). The screen (:mod:`._screen`) predicts each candidate's spec items;
for the best candidate of the search box every failing item is traced to what limits it:

* ``sigma_x`` and the velocity noise (``3 sigma_v < v*``: noise-driven stick-slip): noise. The
  predicted variances are linear in ``D_xi`` and ``D_eta`` for a fixed controller, so the largest
  ``D_eta`` that meets every noise item for some candidate (which also meets the lattice and hold
  items) is solved in closed form and maximized over the candidates:
  ``D_eta <= min_items (L^2 - D_xi p_xi) / p_eta``. When no positive ``D_eta`` suffices the thermal
  noise ``D_xi`` limits (same solve with ``D_eta = 0``).
* the lattice's stick-slip index (``>= threshold`` for every candidate): the ``k_x`` bound. The gain
  ``k_x`` whose quasi-static orbit has an index below the threshold is found by a scan beyond the box.
* the hold ratio (the held command's force error within a sample, ``< 0.1``): ``Ts_min``; the needed
  ``Ts <= 0.1 F_f1 / ((2 pi F_f2/a + k_c) v*)`` in closed form (true plant).
* a robust spec met on the nominal plant but not at a corner of the box: the uncertainty box; the
  largest scale ``s`` of the box (all offsets times ``s``) that the best candidate survives, by bisection.
* the calibration of ``k_c`` (before any screening, in closed form,
  :func:`nanofb.symbolic.calibration_limits`): the estimate carries ``Dk_c/k_c`` times the spring's
  deflection. When the box's ``|Dk_c|/k_c`` exceeds the limit of every loop structure of the search
  box (feed-forward on/off, each ``k_x`` of the grid, integral action), nothing is screened or
  simulated: the report names the needed calibration, ``needs |Dk_c|/k_c <= X %``, and the
  structure that tolerates most.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

from .._params import Design, Spec, Uncertainty
from .._schema import FILE_UNITS
from ..check import check_design, condition_names
from ..symbolic import calibration_limits
from ..validate import box_corners
from ._screen import (
    INTEGRAL_RATES,
    Candidate,
    Prediction,
    SearchBox,
    candidates,
    predict,
    round_sig,
    search_box,
    slip_index,
)

__all__ = ["Limit", "LimitReport", "spec_limits", "screen", "calibration_limit", "gate_failures",
           "corner_score", "SCAN_SITES"]

#: Coarse grid of the limit analysis (the design search refines around its best).
_COARSE_TS = (1.0, 10.0, 100.0)
_COARSE_KX = (1.0, 10.0, 100.0, 1000.0, 1e4, 1e5)
#: Lattice sites of the scan the lattice-constant limit is judged over (the issue's default scan).
SCAN_SITES = 20


@dataclass(frozen=True)
class Limit:
    """One spec item predicted to fail, and what limits it (values in the units named beside them)."""

    spec_key: str
    predicted: float
    allowed: float
    unit: str
    limited_by: str
    needed: float
    needed_unit: str
    text: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite numbers as ``None``)."""
        def fin(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {"spec_key": self.spec_key, "predicted": fin(self.predicted), "allowed": fin(self.allowed),
                "unit": self.unit, "limited_by": self.limited_by, "needed": fin(self.needed),
                "needed_unit": self.needed_unit, "text": self.text}


@dataclass(frozen=True)
class LimitReport:
    """Result of :func:`spec_limits`.

    Attributes
    ----------
    feasible : bool
        The best predicted candidate meets every spec item (and every corner for a robust spec).
    limits : tuple of Limit
    best : Candidate or None
        The best candidate of the screen.
    score : float
        Its worst item ratio (``< 1`` meets the spec).
    predictions : tuple of Prediction
        The screen, best first.
    box : SearchBox
    """

    feasible: bool
    limits: tuple[Limit, ...]
    best: Candidate | None
    score: float
    predictions: tuple[Prediction, ...] = field(repr=False, default=())
    box: SearchBox | None = None

    def lines(self) -> list[str]:
        """One sentence per limit (with units); a single line when feasible."""
        if self.feasible:
            return [f"the analysis predicts the spec is met by {self.best.label()} (worst item ratio "
                    f"{self.score:.3g})"] if self.best else []
        return [lim.text for lim in self.limits]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"feasible": self.feasible, "score": self.score if math.isfinite(self.score) else None,
                "best": None if self.best is None else self.best.label(),
                "limits": [lim.to_dict() for lim in self.limits]}


def screen(design: Design, spec: Spec, box: SearchBox, *, coarse: bool = True,
           keep: Callable[[Candidate], bool] | None = None) -> list[Prediction]:
    """Predictions of the (coarse) grid, best first (lowest score; ties: the larger ``Ts``).

    ``keep``: predict only the candidates it accepts (a robust search: those that pass the check
    over the box, :func:`gate_failures`, a few ms each against a prediction's 0.1 s).
    """
    if coarse:
        Ts = tuple(round_sig(t) for t in (spec.Ts_min * f for f in _COARSE_TS) if t <= max(box.Ts))
        grid = tuple(v for v in _COARSE_KX if box.k_x[0] <= v <= box.k_x[1]) + (box.k_x[1],)
        cands = [c for c in candidates(design, replace(box, Ts=Ts)) if c.k_x in grid]
    else:
        cands = candidates(design, box)
    preds = [predict(design, c) for c in cands if keep is None or keep(c)]
    return sorted(preds, key=lambda p: (p.score(spec, design), -p.candidate.Ts))


def _needed_noise(preds: list[Prediction], spec: Spec, design: Design, key: str) -> float:
    """Largest ``D_key`` (the other noise at the plant's, or 0 for ``D_xi``) meeting every noise item."""
    L = spec.sigma_x_limit(design)
    vmax = design.motion.v_star / 3.0
    best = -math.inf
    for p in preds:
        r = p.ratios(spec, design)
        if not p.stable or max(r.get("stick_slip", 0.0), r["hold"]) >= 1.0:
            continue
        velocity = p.friction != "linear"  # the velocity item applies (see Prediction.ratios)
        if key == "D_eta":
            allow = (L**2 - p.D_xi * p.p_xi) / p.p_eta
            if velocity:
                allow = min(allow, (vmax**2 - p.D_xi * p.pv_xi) / p.pv_eta)
        else:
            allow = min(L**2 / p.p_xi, vmax**2 / p.pv_xi) if velocity else L**2 / p.p_xi
        best = max(best, allow)
    return best


def _needed_kx(design: Design, spec: Spec) -> float:
    """Smallest ``k_x`` [N/m] (feed-forward off) whose lattice orbit has an index below the threshold."""
    kx = 1.0
    while kx < 1e9:
        index, ok = slip_index(design, False, kx)
        if ok and index < spec.stick_slip_threshold:
            return kx
        kx *= 1.2
    return math.inf


def _scaled(design: Design, s: float) -> Design:
    u = design.uncertainty
    return replace(design, uncertainty=Uncertainty(**{k: s * getattr(u, k) for k in u.__dataclass_fields__}))


def corner_score(design: Design, cand: Candidate, spec: Spec) -> float:
    """Worst predicted score of ``cand`` over the corners of the box (the ones validation simulates)."""
    return max((predict(d, cand).score(spec, d) for d in box_corners(design, max_corners=8)), default=0.0)



def gate_failures(design: Design, spec: Spec, cand: Candidate) -> tuple[str, ...]:
    """The continuous rows of ``nanofb check`` that ``cand`` fails on ``design`` (with its box).

    A design the search writes must pass the tool's own check; over an uncertainty box these rows
    hold the closed-form calibration limits of the candidate's loop structure (``calibration_k_c``:
    the static, stiffness and estimator-loop limits on ``|Dk_c|/k_c``; ``calibration_offset``;
    ``calibration_lattice``: the feed-forward's lattice phase over the scan, or Prandtl-Tomlinson on
    the stiffest true lattice without it) and the paper's robust bounds. The sampled rows are the
    screen's own (``rho < 1``).
    """
    return _gate_failures(design, spec, cand)


#: The costly rows (a worst case over the travel's lattice phases), evaluated once the others pass.
_COSTLY_ROWS = ("uncertainty_delta_x_exact", "kI_robust_exact")


@lru_cache(maxsize=4096)
def _gate_failures(design: Design, spec: Spec, cand: Candidate) -> tuple[str, ...]:
    d = replace(cand.apply(design), spec=spec)
    cheap = tuple(n for n in condition_names(uncertain=d.uncertainty is not None) if n not in _COSTLY_ROWS)
    failed = check_design(d, only=cheap).failed or check_design(d, sampled=False).failed
    return tuple(c.brief() for c in failed)


def _robust_best(design: Design, nominal: Design, spec: Spec,
                 preds: list[Prediction]) -> tuple[Prediction, float]:
    """Among the nominally feasible candidates that pass the check over the box, the one with the
    lowest worst-corner score (``inf`` when none passes the check: see :func:`gate_failures`).

    Corners are evaluated for a spread of candidates (per estimator and feed-forward choice: the two
    stiffest and the fastest-settling) to keep the analysis to seconds.
    """
    nominal_ok = [p for p in preds if p.score(spec, nominal) < 1.0]
    ok = [p for p in nominal_ok if not gate_failures(design, spec, p.candidate)]
    if not ok:
        return nominal_ok[0], math.inf
    picked: list[Prediction] = []
    for est in {p.candidate.estimator for p in ok}:
        for ff in (True, False):
            group = [p for p in ok if p.candidate.estimator == est and p.candidate.feedforward == ff]
            group_kx = sorted(group, key=lambda p: -p.candidate.k_x)[:2]
            group_rho = sorted(group, key=lambda p: p.rho)[:1]
            picked += [p for p in group_kx + group_rho if p not in picked]
    scored = [(max(p.score(spec, nominal), corner_score(design, p.candidate, spec)), p) for p in picked]
    worst, best = min(scored, key=lambda sp: sp[0])
    return best, worst


def calibration_limit(design: Design, spec: Spec, box: SearchBox) -> Limit | None:
    """The ``k_c`` calibration limit when the box's ``|Dk_c|/k_c`` exceeds it for every loop structure.

    Each structure of the search box (feed-forward on/off, each ``k_x`` of its grid with integral
    action at the slower slow-pole rate and the fastest ``Ts``) is judged by
    :func:`nanofb.symbolic.calibration_limits` (static, loop stiffness, estimator loop, and the offset
    against ``mean_error_max``); ``None`` when one of them tolerates the box, or without ``Dk_c``.
    """
    u = design.uncertainty
    if u is None or u.Dk_c == 0:
        return None
    p = design.plant
    have = abs(u.Dk_c) / p.k_c
    travel = SCAN_SITES * p.a
    best: tuple[float, str, Any] | None = None
    kxs = sorted({c.k_x for c in candidates(design, box)})
    for ff in box.feedforward:
        for kx in kxs:
            vals = {**design.nominal().values(), "k_x": kx, "k_I": INTEGRAL_RATES[0] * (p.k_c + kx),
                    "Ts": min(box.Ts)}
            lim = calibration_limits(vals, feedforward=ff, travel=travel,
                                     mean_error_max=spec.mean_error_limit(design))
            label = f"feed-forward {'on' if ff else 'off'}, k_x = {kx:.4g} N/m"
            if best is None or lim.kc_rel > best[0]:
                best = (lim.kc_rel, label, lim)
    if best is None or have < best[0]:
        return None
    need, label, lim = best
    parts = ", ".join(f"{k.replace('_', ' ')} {100 * v:.3g} %" for k, v in lim.kc_by.items())
    offset = have * lim.offset_per_eps
    text = (f"k_c calibration: |Dk_c|/k_c = {100 * have:.3g} % exceeds what any loop of the search box "
            f"tolerates: needs |Dk_c|/k_c <= {100 * need:.3g} % (most tolerant: {label}; its limits: "
            f"{parts}); the k_c error alone offsets the tip by {offset:.3g} nm against mean_error_max "
            f"{spec.mean_error_limit(design):.3g} nm: calibrate k_c to {100 * need:.2g} %")
    return Limit("calibration", have, need, "1", "Dk_c", need * p.k_c, "N/m", text)


def spec_limits(design: Design, spec: Spec | None = None) -> LimitReport:
    """Predict whether the spec can be met in the search box, and what limits it when not.

    Parameters
    ----------
    design : Design
        The plant (and uncertainty box); its controller is replaced by the screen's candidates.
    spec : Spec or None
        Default the design's own (or the default :class:`~nanofb.Spec`).

    Returns
    -------
    LimitReport
        ``feasible``, and one :class:`Limit` per failing item with the value needed, computed.

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.design import spec_limits
    >>> r = spec_limits(PRESETS["weak-noise"])
    >>> r.feasible, r.limits[0].limited_by
    (False, 'D_eta')
    """
    spec = spec or design.spec_or_default
    nominal = design.nominal()
    box = search_box(design, spec)
    robust = spec.is_robust(design)
    calib = calibration_limit(design, spec, box) if robust else None
    if calib is not None:  # ruled out in closed form: nothing to screen
        return LimitReport(feasible=False, limits=(calib,), best=None, score=math.inf, box=box)
    keep = (lambda c: not gate_failures(design, spec, c)) if robust else None
    preds = screen(nominal, spec, box, keep=keep)
    if robust and not preds:  # the coarse grid misses the window the box leaves: the full grid, pruned
        preds = screen(nominal, spec, box, keep=keep, coarse=False)
    if not preds:  # a robust spec that no candidate's loop structure survives: name the rows
        preds = screen(nominal, spec, box)
        failing = gate_failures(design, spec, preds[0].candidate)
        text = ("no candidate of the search box passes nanofb check over the uncertainty box; the best on "
                f"the nominal plant ({preds[0].candidate.label()}) fails " + "; ".join(failing))
        return LimitReport(feasible=False, limits=(Limit("robust", math.inf, 1.0, "1", "check", math.nan, "1",
                                                         text),),
                           best=preds[0].candidate, score=math.inf, predictions=tuple(preds), box=box)
    best = preds[0]
    score = best.score(spec, nominal)
    limits: list[Limit] = []
    tp = design.true_plant()
    ratios = best.ratios(spec, nominal)
    noise_fail = [k for k in ("sigma_x", "velocity_noise") if ratios.get(k, 0.0) >= 1.0]
    if noise_fail:
        need_eta = _needed_noise(preds, spec, nominal, "D_eta")
        key, need = (("D_eta", need_eta) if need_eta > 0 else
                     ("D_xi", _needed_noise(preds, spec, nominal, "D_xi")))
        unit = FILE_UNITS[key]
        have = getattr(design.plant, key)
        for item in noise_fail:
            if item == "sigma_x":
                pred, allowed, sk, u = best.sigma_x(), spec.sigma_x_limit(design), "sigma_x_max", "nm"
                what = f"sigma_x {pred:.3g} nm > sigma_x_max {allowed:.3g} nm"
            else:
                pred, allowed, sk, u = 3 * best.sigma_v(), design.motion.v_star, "stick_slip", "nm/s"
                what = (f"3 sigma_v = {pred:.3g} nm/s > v* = {allowed:.3g} nm/s "
                        "(noise stops the tip: stick-slip)")
            even = " even with D_eta = 0" if key == "D_xi" else ""
            text = (f"{what} for the best causal design ({best.candidate.label()}): limited by "
                    f"{key} = {have:.3g} {unit}; needed {key} <= {need:.3g} {unit} ({have / need:.3g}x lower)"
                    f"{even}" if need > 0 else
                    f"{what}: limited by {key}; no positive value meets it in the search box")
            limits.append(Limit(sk, pred, allowed, u, key, need, unit, text))
    if ratios.get("stick_slip", 0.0) >= 1.0 and best.stable:
        need = _needed_kx(nominal, spec)
        text = (f"lattice stick-slip index {best.slip_index:.3g} >= {spec.stick_slip_threshold:g} at "
                f"k_x <= {box.k_x[1]:.4g} N/m: limited by the k_x bound; needed k_x >= {need:.4g} N/m "
                "(feed-forward off, Prandtl-Tomlinson)")
        limits.append(Limit("stick_slip_threshold", best.slip_index, spec.stick_slip_threshold, "1",
                            "k_x_max", need, "N/m", text))
    if ratios.get("hold", 0.0) >= 1.0:
        need = 0.1 * tp.F_f1 / ((2 * math.pi * tp.F_f2 / tp.a + tp.k_c) * design.motion.v_star)
        limits.append(Limit("stick_slip", best.hold_ratio, 0.1, "1", "Ts_min", need, "s",
                            f"the held command misses {best.hold_ratio:.3g} of the friction's linear range "
                            f"per sample at Ts >= Ts_min = {spec.Ts_min:.3g} s: limited by Ts_min; needed "
                            f"Ts <= {need:.3g} s"))
    if "stable" in ratios:
        limits.append(Limit("stick_slip", math.inf, 1.0, "1", "Ts_min", math.nan, "s",
                            "no candidate of the search box has a stable sampled loop with a lattice orbit"))
    feasible = not limits
    if feasible and robust:
        best, worst = _robust_best(design, nominal, spec, preds)
        failing = gate_failures(design, spec, best.candidate) if math.isinf(worst) else ()
        if failing:
            feasible = False
            limits.append(Limit("robust", math.inf, 1.0, "1", "check", math.nan, "1",
                                "no candidate that meets the spec on the nominal plant passes nanofb check "
                                f"over the uncertainty box; the best ({best.candidate.label()}) fails "
                                + "; ".join(failing)))
        elif worst >= 1.0:
            lo, hi = 0.0, 1.0
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                ok = corner_score(_scaled(design, mid), best.candidate, spec) < 1.0
                lo, hi = (mid, hi) if ok else (lo, mid)
            feasible = False
            limits.append(Limit("robust", worst, 1.0, "1", "uncertainty", lo, "1",
                                f"the most robust nominal design ({best.candidate.label()}) fails at a "
                                f"corner of the uncertainty box (worst item ratio {worst:.3g}): limited by "
                                f"the uncertainty box; needed: the box scaled by <= {lo:.3g}"))
        score = max(best.score(spec, nominal), worst)
    return LimitReport(feasible=feasible, limits=tuple(limits), best=best.candidate, score=score,
                       predictions=tuple(preds), box=box)
