"""``design_validate``: screen by analysis, simulate the best candidates, stop on the confidence rule.

1. Screen (:func:`._limits.spec_limits`): the coarse grid of :mod:`._screen` on the nominal plant.
2. Refine: around the best candidates, ``k_x`` x {1/2, 2} (and x 2**(+-1/2) for a robust spec),
   ``Ts`` x {1/2, 2} (``>= Ts_min``), the slow-pole rate x {1/3, 3}. Candidates meeting every
   predicted item with margin 0.9 are ranked by the cost of their validation (the spectral radius
   sets ``t_end = 10 tau``, the scan length a floor); the others follow by score. A robust spec
   simulates only candidates that pass ``nanofb check`` over the box (the closed-form calibration
   limits of their loop structure: :func:`._limits.gate_failures`), the most robust of the limit
   analysis first, then by the worst predicted corner.
3. Simulate: each of the best :data:`N_SIMULATED` candidates is validated (``validate_design``: its
   estimator, the spec's items with 95 % upper confidence bounds, stick-slip on every run, the box's
   corners and samples when robust) with :data:`SEEDS` independent seeds of ``n_paths`` paths, then
   once with the final settings (``seed``, 20 paths, the default duration): exactly the run that
   ``nanofb validate OUT --seed SEED`` repeats. The first candidate that passes them all is the design.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from .._config import CostError
from .._params import Design, Spec
from .._schema import FILE_UNITS
from ..sim import simulation_cost
from ..validate import ValidationResult, default_t_end, validate_design
from ._limits import Limit, LimitReport, corner_score, gate_failures, spec_limits
from ._screen import Candidate, Prediction, SearchBox, predict, round_sig

__all__ = ["DesignSearch", "design_validate", "N_SIMULATED", "SEEDS"]

#: Candidates simulated at most.
N_SIMULATED = 3
#: Extra seeds of the screening validations (paths each: :data:`SCREEN_PATHS`).
SEEDS = 2
SCREEN_PATHS = 8
FINAL_PATHS = 20
#: Robust search: candidates (passing the check over the box) ranked by their worst predicted corner.
ROBUST_RANKED = 8


@dataclass(frozen=True)
class DesignSearch:
    """Result of :func:`design_validate`.

    Attributes
    ----------
    validated : bool
    design : Design
        The best candidate (validated or not), with the spec.
    validation : ValidationResult or None
        Its final validation (the run ``nanofb validate`` repeats); ``None`` when no candidate could
        be simulated (the cost pre-flight refused them all: see ``tried``).
    limits : LimitReport
    edges : tuple of str
        Search-box edges the design lies on, with units.
    tried : tuple of dict
        Each simulated candidate and its outcome.
    """

    validated: bool
    design: Design
    validation: ValidationResult | None
    limits: LimitReport
    edges: tuple[str, ...] = ()
    tried: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    def header(self) -> str:
        """The design file's header comment: verdict, controller, validation table, limits."""
        c = self.design.controller
        lines = [f"nanofb design --validate: {'VALIDATED' if self.validated else 'NOT validated'}",
                 f"estimator {c.estimator}, feed-forward {'on' if c.feedforward else 'off'}, "
                 f"k_x = {c.k_x:.6g} {FILE_UNITS['k_x']}, k_I = {c.k_I:.6g} {FILE_UNITS['k_I']}, "
                 f"Ts = {c.sample_period:.6g} s",
                 self.validation.summary_line() if self.validation else
                 ("not simulated (see tried)" if self.tried else
                  "not simulated: the analysis rules the design out (see limit)"), ""]
        if self.validation is not None:
            lines += self.validation.check.table().splitlines()
        lines += [f"edge of the search box: {e}" for e in self.edges]
        lines += [f"simulated: {t['candidate']}, seed {t['seed']}, {t['paths']} paths: "
                  + ("pass" if t["passed"] else "FAIL " + ", ".join(t["failed"])) for t in self.tried]
        if not self.validated:
            lines += ([f"limit: {t}" for t in self.limits.lines()]
                      or ["limit: none identified by the analysis"])
        return "\n".join(lines)

    def to_json(self) -> str:
        """One JSON object: verdict, design values (SI), validation, limits, edges, candidates tried."""
        c = self.design.controller
        doc = {"validated": self.validated, "design": self.design.name,
               "controller": {"estimator": c.estimator, "feedforward": c.feedforward, "k_x_N_per_m": c.k_x,
                              "k_I_N_per_m_s": c.k_I, "Ts_s": c.sample_period, "T_s": c.T},
               "validation": None if self.validation is None else self.validation.to_dict(),
               "limits": self.limits.to_dict(),
               "edges": list(self.edges), "tried": list(self.tried)}
        return json.dumps(doc, allow_nan=False, default=lambda v: None if isinstance(v, float) else str(v))


def _robust_order(design: Design, spec: Spec, preds: list[Prediction], first: Candidate) -> list[Prediction]:
    """A robust search's simulation order: among the candidates that pass ``nanofb check`` over the
    box (:func:`._limits.gate_failures`), the first :data:`ROBUST_RANKED` are judged at the corners
    too; those predicted to meet the spec everywhere with margin 0.9 come first, cheapest validation
    first (the best of the limit analysis, ``first``, among them), then the rest by their worst
    predicted corner; the candidates that fail the check come last."""
    nominal = design.nominal()
    passing = [p for p in preds
               if p.score(spec, nominal) < 1.0 and not gate_failures(design, spec, p.candidate)]
    if not any(p.candidate == first for p in passing[:ROBUST_RANKED]):
        passing = [p for p in passing if p.candidate == first] + passing
    head = passing[:ROBUST_RANKED]

    def key(p: Prediction) -> tuple[int, float]:
        worst = max(p.score(spec, nominal), corner_score(design, p.candidate, spec))
        return (0, validation_seconds(design, p)) if worst < 0.9 else (1, worst)

    head = sorted(head, key=key)
    return head + [p for p in preds if p not in head]


def _refine(design: Design, spec: Spec, box: SearchBox, preds: list[Prediction], *,
            fine: bool = False, keep: Callable[[Candidate], bool] | None = None) -> list[Prediction]:
    """Neighbours of the best few candidates, predicted; all predictions ranked (see the module docstring).

    ``fine`` (a robust search, whose calibration limits bound ``k_x`` from above and the lattice
    from below) adds the ``k_x`` steps ``x 2**(+-1/2)``; ``keep`` skips the neighbours it rejects
    (a robust search: those failing the check over the box).
    """
    seen = {p.candidate for p in preds}
    extra = []
    steps = (0.5, 2 ** -0.5, 1.0, 2 ** 0.5, 2.0) if fine else (0.5, 1.0, 2.0)
    for p in preds[:3]:
        c = p.candidate
        rate = c.k_I / (design.plant.k_c + c.k_x)
        for kx in (c.k_x * f for f in steps):
            for Ts in (c.Ts / 2, c.Ts, c.Ts * 2):
                for r in (rate / 3, rate, rate * 3):
                    if not (box.k_x[0] <= kx <= box.k_x[1] and spec.Ts_min <= Ts * (1 + 1e-12)):
                        continue
                    kI = min(max(r * (design.plant.k_c + kx), box.k_I[0]), box.k_I[1])
                    cand = Candidate(c.estimator, c.feedforward, round_sig(max(Ts, spec.Ts_min)),
                                     round_sig(kx), round_sig(kI))
                    if cand not in seen:
                        seen.add(cand)
                        if keep is None or keep(cand):
                            extra.append(predict(design, cand))
    allp = list(preds) + extra
    best = min(p.score(spec, design) for p in allp)
    return sorted(allp, key=lambda p: _rank(p, spec, design, best))


def validation_seconds(design: Design, p: Prediction, *, n_paths: int = FINAL_PATHS) -> float:
    """Estimated seconds of one validation run of candidate ``p`` (:func:`nanofb.sim.simulation_cost`).

    The duration is the one ``validate_design`` picks: ``10 tau``, ``tau = -Ts/ln(rho)``.
    """
    d = p.candidate.apply(design).nominal()
    tau = -p.candidate.Ts / math.log(p.rho) if 0.0 < p.rho < 1.0 else math.inf
    return simulation_cost(d, t_end=default_t_end(d, tau), n_paths=n_paths).seconds


def _rank(p: Prediction, spec: Spec, design: Design, best: float) -> tuple[int, float]:
    """Meeting every predicted item with margin 0.9: cheapest validation first. Otherwise, within 2x
    of the best score (an infeasible box: the candidate that confirms it cheapest), then by score."""
    s = p.score(spec, design)
    if s < 0.9:
        return (0, validation_seconds(design, p))
    if math.isfinite(s) and s <= 2.0 * best:
        return (1, validation_seconds(design, p))
    return (2, s)


def _say(progress: bool | Callable[[str], None]) -> Callable[[str], None]:
    if callable(progress):
        return progress

    def echo(text: str) -> None:
        if progress:
            print(f"design: {text}", file=sys.stderr, flush=True)
    return echo


def design_validate(design: Design, *, spec: Spec | None = None, seed: int = 0, scheduler: Any = None,
                    progress: bool | Callable[[str], None] = True) -> DesignSearch:
    """Search the spec's box for a controller that the nonlinear simulator validates.

    Parameters
    ----------
    design : Design
        The plant, motion, uncertainty and initial state; its controller is the starting point.
    spec : Spec or None
        Default the design's own spec (or the default :class:`~nanofb.Spec`).
    seed : int
        Seed of the final validation (the screening validations use ``seed + 1, ...``).
    scheduler : optional
        A Dask scheduler (client) for the ensembles; default local threads.
    progress : bool or callable
        Print one line per stage to stderr, or pass each line to this callable (the notebook panel).

    Returns
    -------
    DesignSearch
        ``validated`` with the design, its validation, the analysis' limits and the box edges hit.
    """
    spec = spec or design.spec_or_default
    say = _say(progress)
    say("screening the search box by the sampled-loop analysis ...")
    limits = spec_limits(design, spec)
    if limits.best is None:  # ruled out in closed form (the calibration limit): nothing to simulate
        say("NOT validated: " + "; ".join(limits.lines()))
        return DesignSearch(validated=False, design=replace(design, spec=spec), validation=None,
                            limits=limits)
    robust = spec.is_robust(design)
    keep = (lambda c: not gate_failures(design, spec, c)) if robust else None
    preds = _refine(design.nominal(), spec, limits.box, list(limits.predictions), fine=robust, keep=keep)
    if robust and limits.feasible:
        preds = _robust_order(design, spec, preds, limits.best)
    say(f"{len(preds)} candidates analysed; predicted best: {preds[0].candidate.label()} "
        f"(worst item ratio {preds[0].score(spec, design.nominal()):.3g})")
    tried: list[dict[str, Any]] = []
    chosen: tuple[Design, ValidationResult] | None = None
    first: tuple[Design, ValidationResult] | None = None
    # a predicted-infeasible box: simulate its best candidate once, to confirm (not to search)
    n_sim = N_SIMULATED if preds[0].score(spec, design.nominal()) < 1.0 else 1
    for i, p in enumerate(preds[:n_sim]):
        cand_design = replace(p.candidate.apply(design), spec=spec, name=design.name)
        ok = True
        for k in range(SEEDS):
            say(f"candidate {i + 1}/{n_sim}: {p.candidate.label()}: seed {seed + 1 + k} ...")
            try:
                v = validate_design(cand_design, n_paths=SCREEN_PATHS, seed=seed + 1 + k, progress=False,
                                    scheduler=scheduler)
            except CostError as exc:
                tried.append({"candidate": p.candidate.label(), "seed": seed + 1 + k, "paths": SCREEN_PATHS,
                              "passed": False, "failed": [f"not simulated: {exc}"]})
                ok = False
                break
            tried.append({"candidate": p.candidate.label(), "seed": seed + 1 + k, "paths": SCREEN_PATHS,
                          "passed": v.all_passed, "failed": [c.name for c in v.check.failed]})
            if first is None:
                first = (cand_design, v)
            if not v.all_passed:
                ok = False
                break
        if not ok:
            continue
        say(f"candidate {i + 1}: final validation, seed {seed}, {FINAL_PATHS} paths ...")
        try:
            v = validate_design(cand_design, n_paths=FINAL_PATHS, seed=seed, progress=False,
                                scheduler=scheduler)
        except CostError as exc:
            tried.append({"candidate": p.candidate.label(), "seed": seed, "paths": FINAL_PATHS,
                          "passed": False, "failed": [f"not simulated: {exc}"]})
            continue
        tried.append({"candidate": p.candidate.label(), "seed": seed, "paths": FINAL_PATHS,
                      "passed": v.all_passed, "failed": [c.name for c in v.check.failed]})
        first = (cand_design, v) if first is None else first
        if v.all_passed:
            chosen = (cand_design, v)
            break
    validated = chosen is not None
    if chosen is None and first is None:  # nothing could be simulated: the best prediction, unvalidated
        first = (replace(preds[0].candidate.apply(design), spec=spec, name=design.name), None)
    best_design, val = chosen if chosen is not None else first
    best_cand = next(p.candidate for p in preds
                     if p.candidate.apply(design).controller == best_design.controller)
    edges = tuple(limits.box.edges(best_cand))
    if not validated and not limits.limits and val is not None:
        limits = replace(limits, limits=(_sim_limit(val),))
    say(("VALIDATED: " if validated else "NOT validated: ") + best_cand.label())
    return DesignSearch(validated=validated, design=best_design, validation=val, limits=limits, edges=edges,
                        tried=tuple(tried))


def _sim_limit(val: ValidationResult) -> Limit:
    """The failing simulated items when the analysis predicted none (its linearization too optimistic)."""
    failed = val.check.failed
    names = ", ".join(c.brief() for c in failed)
    c = failed[0] if failed else None
    return Limit(c.name if c else "none", c.lhs if c else math.nan, c.rhs if c else math.nan,
                 c.unit if c else "1", "nonlinearity", math.nan, "1",
                 f"the analysis predicts the spec is met but the simulation fails {names}: the loop leaves "
                 "the range of its linearization (no plant value computed)")
