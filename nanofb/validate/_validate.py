"""``nanofb validate``: the nonlinear simulator judged against the design's spec.

For the design (and, when its spec is robust, each corner of its uncertainty box and seeded
samples inside it) an ensemble is run with the design's own estimator (``controller.estimator``,
unless ``controller`` names another) and these conditions are evaluated, in the same
:class:`~nanofb.check.Condition` form as ``nanofb check``, against the spec (:class:`~nanofb.Spec`,
defaults where the design has no ``[spec]``):

``no_divergence``
    every path reached ``t_end`` (lhs: failed paths, rhs: 1, relation ``<``).
``mean_error``
    the 95 % upper confidence bound ``|E(x) - x*| + 1.645 SE`` over the stationary window (second
    half) against ``spec.mean_error_max`` [nm] (default ``a/4``); linear prediction 0.
``sigma_x``
    ``sigma_x + 1.645 SE`` against ``spec.sigma_x_max`` [nm] (default ``a/4``), with the linear
    predictions beside (the sampled loop's ``dlyap`` and the continuous Lyapunov variance).
``no_stick_slip`` (unless ``spec.stick_slip = "allow"``)
    stick-slip index (see :class:`~nanofb.validate.StickSlip`) below ``spec.stick_slip_threshold``.

``no_stick_slip_paths`` (unless ``spec.stick_slip = "allow"``)
    the same criterion on every path (:class:`~nanofb.validate.PathSlips`): the largest per-path
    index against ``threshold + z f`` (the threshold net of one path's noise floor ``f``).
``slip_max``, ``dissipation_max`` (when the spec bounds them)
    the largest slip [nm] and the largest energy dissipated per lattice site [nN nm] of any path
    (docs/design.md); both are reported in every ``no_stick_slip_paths`` description and in
    :attr:`ValidationResult.slips` either way.
``calibration_offset`` (when the runs include a k_c error and the estimator infers x from the force)
    the offset ``eps F_f(v*)/k_c`` that a relative k_c error ``eps`` puts into the position estimate
    and no causal loop can remove, largest over the box, against ``spec.mean_error_max``; each run's
    own offset is shown beside its measured mean error.

The stationary window (second half) spans at least ``spec.scan_length`` of travel (default
``20 a``); the estimated cost of all runs is said before they start (stderr, with progress on) and
kept in :attr:`ValidationResult.notes`.

The default duration is ``10 tau`` of the slowest closed-loop time constant ``tau`` (at most 20 s);
a shorter ``t_end`` than ``5 tau`` is warned about (:attr:`ValidationResult.notes`).

The runs go nominal first, then the corners, then the samples. A run whose every path failed ends
the validation there (:attr:`ValidationResult.stopped` names that run and the time its first path
failed): the design is refused, and the remaining runs, each as hopeless and often slower (a
diverging path refines its steps until the kernel's work limit stops it), are not made.
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .._inputs import InputError
from .._params import Design, DesignError, Spec, Uncertainty
from .._ranges import check_ranges
from ..analysis import sampled_cost_note, settled_loop_map
from ..check import CheckResult, Condition, check_design
from ..html import check_table_html
from ..sim import MIN_STATIONARY_PATHS, SimResult, design_controller
from ._metrics import PathSlips, path_slips_of, stick_slip, stick_slip_window
from ._runs import Runner, RunSettings
from ._spec import (
    Z95,
    SpecPrediction,
    default_t_end,
    judged_travel,
    round_to_samples,
    scan_t_end,
    spec_prediction,
    upper_bound,
)

__all__ = ["ValidationResult", "validate_design", "box_corners", "box_samples", "calibration_offset",
           "worst_calibration_offset"]

#: Controllers that pass the true position to the law (no force-to-position calibration).
_POSITION_PASSING = ("ideal", "analysis")



_SRC = "nanofb: nanofb/validate/_validate.py"


@dataclass(frozen=True)
class ValidationResult:
    """Result of :func:`validate_design`: a :class:`CheckResult` plus the runs."""

    check: CheckResult
    runs: list[dict[str, Any]]
    corners: int
    samples: int = 0
    t_end: float = math.nan
    prediction: SpecPrediction | None = None
    notes: tuple[str, ...] = ()
    robust: bool = False
    slips: tuple[tuple[str, PathSlips], ...] = ()
    calibration_offsets: tuple[tuple[str, float], ...] = ()
    stopped: str = ""

    @property
    def all_passed(self) -> bool:
        """True when every condition of every run holds."""
        return self.check.all_passed

    def to_dict(self) -> dict[str, Any]:
        """``{"design", "all_passed", "conditions", "corners", "runs"}`` (values SI).

        The conditions have the fields of ``nanofb check --json``; ``margin`` and ``travel``,
        which mean nothing for a simulation, are left out.
        """
        d = self.check.to_dict()
        del d["margin"], d["travel"]
        d["corners"] = self.corners
        d["samples"] = self.samples
        d["t_end_s"] = self.t_end
        d["prediction"] = None if self.prediction is None else self.prediction.to_dict()
        d["notes"] = list(self.notes)
        d["slips"] = {name: s.to_dict() for name, s in self.slips}
        d["calibration_offsets_nm"] = dict(self.calibration_offsets)
        d["stopped"] = self.stopped or None
        d["runs"] = self.runs
        return d

    def summary_line(self) -> str:
        """One line: the verdict, and the uncertainty runs only for a robust spec."""
        verdict = "VALIDATED" if self.all_passed else "NOT validated"
        if self.stopped:
            return f"{verdict}: {self.stopped} (t_end = {self.t_end:.6g} s)"
        if not self.robust:
            return f"{verdict} against the spec (nominal plant, t_end = {self.t_end:.6g} s)"
        return (f"{verdict} against the spec on the nominal plant, {self.corners} uncertainty corners and "
                f"{self.samples} samples inside the box (t_end = {self.t_end:.6g} s)")

    def _repr_html_(self) -> str:
        """Jupyter: the conditions table of the runs, pass/fail coloured."""
        return check_table_html(self.check,
                                title=f"nanofb validate: {self.check.design} ({self.summary_line()})")

    def to_junit_xml(self) -> str:
        """JUnit XML: suite ``nanofb validate <design>``, one test case per condition."""
        return self.check.to_junit_xml(command="validate")


def _corner_signs(k: int, max_corners: int) -> list[tuple[float, ...]]:
    """Sign patterns of ``k`` offsets: all ``2**k`` when they fit, else a balanced subset.

    The subset is the rows of a Sylvester-Hadamard matrix of order ``n > k`` (columns ``1..k``; row 0
    is the diagonal all ``+``), then their fold-overs (every sign flipped; the first is all ``-``):
    with ``max_corners <= n`` every offset is varied at both signs equally often and every pair of
    offsets meets in all four sign combinations (an orthogonal array of strength 2). The former
    choice, every ``2**k/max_corners``-th pattern in lexicographic order, left the last offsets at
    ``+`` on every corner.
    """
    if 2 ** k <= max_corners:
        return list(itertools.product((1.0, -1.0), repeat=k))
    n = 1
    while n <= k:
        n *= 2
    H = np.array([[1.0]])
    while H.shape[0] < n:
        H = np.block([[H, H], [H, -H]])
    rows = [tuple(float(v) for v in r) for r in H[:, 1:k + 1]]
    rows += [tuple(-v for v in r) for r in rows]
    return rows[:max_corners]


def box_corners(design: Design, *, max_corners: int = 16) -> list[Design]:
    """Designs at the corners of the uncertainty box ``nominal + [-|D|, |D|]``.

    Only the non-zero offsets are varied; at most ``max_corners`` corners are returned (all of them
    when there are few enough, else a balanced fractional factorial starting at the all-``+`` diagonal,
    deterministically: :func:`_corner_signs`).
    """
    if design.uncertainty is None:
        return []
    u = design.uncertainty
    keys = [f.name for f in fields(Uncertainty) if getattr(u, f.name) != 0]
    signs = _corner_signs(len(keys), max_corners)
    out = []
    for sg in signs:
        vals = {k: s * abs(getattr(u, k)) for k, s in zip(keys, sg, strict=True)}
        tag = "".join("+" if s > 0 else "-" for s in sg)
        try:
            out.append(replace(design, uncertainty=Uncertainty(**vals), name=f"{design.name}[{tag}]"))
        except DesignError:
            continue  # a corner with a non-physical true plant is outside the admissible box
    return out


def box_samples(design: Design, n: int, *, seed: int = 0) -> list[Design]:
    """``n`` designs with offsets drawn uniformly in ``[-|D|, |D|]`` (seeded; non-physical ones skipped)."""
    if design.uncertainty is None or n <= 0:
        return []
    u = design.uncertainty
    keys = [f.name for f in fields(Uncertainty) if getattr(u, f.name) != 0]
    rng = np.random.default_rng([int(seed), 11])
    out = []
    for i in range(n):
        vals = {k: float(rng.uniform(-1.0, 1.0)) * abs(getattr(u, k)) for k in keys}
        try:
            out.append(replace(design, uncertainty=Uncertainty(**vals), name=f"{design.name}[s{i}]"))
        except DesignError:
            continue
    return out


def calibration_offset(design: Design, controller: str | None = None) -> float:
    """The mean position offset [nm] a k_c error gives a loop that infers x from the force.

    The estimator computes ``xhat = u - F_m / k_c`` with the nominal ``k_c`` while the measured force
    is ``F_m = k_c,true (u - x)``; with ``eps = Dk_c / k_c`` this is ``xhat = x - eps (u - x)``.
    Integral action holds the mean of ``xhat`` on ``x*``, and in sliding the mean deflection is
    ``u - x = F_f(v*) / k_c,true`` (the lattice force averages out over a site), so
    ``E(x) - x* = eps F_f(v*) / k_c,true`` whatever the gains: no causal loop that sees x only
    through the force removes it. ``F_f(v*) = F_f0 + F_f1 ln(v*/v_1)`` of the true plant. Zero for
    a controller that passes the true position (``ideal``, ``analysis``).

    It is the mean part of the derived ``xhat - x = -delta (F + F_f2 sin(2 pi x/a))``,
    ``delta = Dk_c/(k_c k_c,true)`` (:func:`nanofb.symbolic.calibration_exprs`, ``"offset"``;
    ``eps/k_c,true = delta``), written out here in closed form.
    """
    if controller in _POSITION_PASSING or design.uncertainty is None or design.uncertainty.Dk_c == 0:
        return 0.0
    true = design.true_plant()
    eps = design.uncertainty.Dk_c / design.plant.k_c
    return eps * (true.F_f0 + true.F_f1 * math.log(design.motion.v_star / true.v_1)) / true.k_c


def worst_calibration_offset(design: Design, controller: str | None = None) -> float:
    """Largest ``|calibration_offset|`` [nm] over the box's corners in ``k_c``, ``F_f0``, ``F_f1``, ``v_1``.

    The offset is monotonic in each of these offsets (the other offsets do not enter), so its
    largest magnitude over the box lies at a corner; corners with a non-physical plant are skipped.
    """
    u = design.uncertainty
    if controller in _POSITION_PASSING or u is None or u.Dk_c == 0:
        return 0.0
    names = [n for n in ("Dk_c", "DF_f0", "DF_f1", "Dv_1") if getattr(u, n) != 0]
    worst = 0.0
    for signs in itertools.product((1.0, -1.0), repeat=len(names)):
        vals = {n: s * abs(getattr(u, n)) for n, s in zip(names, signs, strict=True)}
        try:
            corner = replace(design, uncertainty=Uncertainty(**vals))
            worst = max(worst, abs(calibration_offset(corner, controller)))
        except (DesignError, ValueError):
            continue
    return worst


def _cost_note(design: Design, cost: Any, n_runs: int, t_end: float) -> str:
    """The pre-flight's estimate in one line (said before the runs start)."""
    sec = cost.seconds
    shown = f"{sec:.3g} s" if sec < 120 else f"{sec / 60:.3g} min"
    travel = judged_travel(design, t_end)
    return (f"estimated cost: about {shown} for {n_runs} runs of {cost.n_paths // max(n_runs, 1)} paths x "
            f"{t_end:.6g} s ({cost.samples_per_path:.3g} controller samples per path); travel judged "
            f"{travel:.4g} nm = {travel / design.plant.a:.4g} lattice constants (stationary half)")


def _hot_tip_hint(design: Design, controller: str) -> str:
    """Why a position-passing estimator diverges when the noise is not weak (docs/simulator.md)."""
    if controller not in ("ideal", "analysis"):
        return ""
    if check_design(design.nominal())["weak_noise_velocity"].passed:
        return ""
    m = settled_loop_map(design)
    if m.stable:
        return ""
    return (f"; hot tip: the settled sampled loop grows by {m.spectral_radius:.3g} per sample "
            "(k_x > k_c, nanofb.analysis.settled_loop_map)")


def _friction_note(design: Design, failed: int, n_paths: int) -> str | None:
    """Why paths diverge under a nonlinear friction law on a hot tip, in one line (or ``None``).

    The log law (``smooth``/``paper``) applied to the instantaneous velocity of a thermal tip whose
    velocity spread ``sigma_v = sqrt(D_xi v*/(2 F_f1 m))`` exceeds ``v*/3`` gives little damping at high
    speed and a Coulomb-like reversal near ``v = 0``: the tip runs hot (docs/design.md).
    """
    p = design.plant
    if not failed or p.friction == "linear":
        return None
    sigma_v = math.sqrt(p.D_xi * design.motion.v_star / (2.0 * p.F_f1 * p.m))
    if 3.0 * sigma_v < design.motion.v_star:
        return None
    return (f"{failed} of {n_paths} paths diverged under the {p.friction!r} friction law: the thermal "
            f"sigma_v = {sigma_v:.3g} nm/s > v*/3 = {design.motion.v_star / 3:.3g} nm/s visits velocities "
            "where the log law is far from linear (a hot tip); friction = \"linear\" is the tip with "
            "friction linear about v* (fluctuation-dissipation consistent)")


def _cond(name, passed, lhs, rhs, unit, desc, relation="<") -> Condition:
    ratio = lhs / rhs if rhs not in (0, 0.0) else math.inf
    return Condition(
        name=name,
        passed=bool(passed),
        lhs=float(lhs),
        rhs=float(rhs),
        unit=unit,
        ratio=float(ratio),
        source=_SRC,
        relation=relation,
        gain_dependent=True,
        description=desc,
    )


def _prediction(design: Design, nominal: Design, entry: Any, controller: str | None,
                notes: list[str]) -> SpecPrediction | None:
    """The sampled loop's linear prediction for ``design`` where it applies (else None, with a note)."""
    name = getattr(entry, "name", entry)
    try:
        known = ("paper", "direct", "kalman", "ideal", "analysis")
        est = name if isinstance(entry, str) and name in known else None
        cost = sampled_cost_note(nominal) if est in (None, "paper") else None
        wanted = (est or controller is None) and not cost
        with np.errstate(over="ignore", invalid="ignore"):  # extreme plants: an overflow is "unstable"
            pred = spec_prediction(design, estimator=est) if wanted else None
        if cost:
            notes.append("no sampled-loop prediction: " + cost.split(": ", 1)[1].split("; ")[0])
    except (DesignError, ValueError, np.linalg.LinAlgError) as exc:
        pred = None
        notes.append(f"no sampled-loop prediction: {exc}")
    return pred


def _run_conditions(d: Design, res: SimResult, tag: str, name: str, spec: Spec, limits: tuple[float, float],
                    beside: str, found: _Found) -> list[Condition]:
    """The spec's conditions on one run: no divergence, mean error, sigma_x, stick-slip, slip bounds.

    ``limits`` are the spec's mean-error and sigma_x limits [nm]; ``beside`` the linear prediction's
    text for the sigma_x row (of the nominal plant's run); ``found`` collects the run's per-path
    slip measures, calibration offset and its note.
    """

    lim_m, lim_s = limits
    conds: list[Condition] = []
    failed = res.ds.attrs["n_paths"] - res.n_ok
    conds.append(
        _cond(
            f"no_divergence{tag}",
            failed == 0,
            failed,
            1,
            "paths",
            f"paths that failed ({res.status_counts()}){_hot_tip_hint(d, name) if failed else ''}",
        )
    )
    if res.n_ok < MIN_STATIONARY_PATHS:
        return conds
    st = res.stationary()
    err, se = st["mean_error_nm"], st["mean_error_se_nm"]
    ub = upper_bound(err, se)
    off = calibration_offset(d, name)
    found.offsets.append((d.name, off))
    conds.append(_cond(f"mean_error{tag}", ub <= lim_m, ub * 1e-9, lim_m * 1e-9, "m",
                       f"E(x) - x* = {err:.3g} nm (|.| + {Z95:.3g} SE, SE {se:.2g} nm) vs spec "
                       f"mean_error_max; calibration offset eps F_f(v*)/k_c = {off:.3g} nm (no causal "
                       "loop removes it); linear prediction 0 nm"))
    sig, sse = st["sigma_x_nm"], st["sigma_x_se_nm"]
    ub = upper_bound(sig, sse)
    conds.append(_cond(f"sigma_x{tag}", ub <= lim_s, ub * 1e-9, lim_s * 1e-9, "m",
                       f"sigma_x sim {sig:.3g} nm + {Z95:.3g} SE ({sse:.2g} nm) vs spec sigma_x_max"
                       + beside))
    if spec.stick_slip == "forbid":
        slip = stick_slip(res, d, threshold=spec.stick_slip_threshold)
        conds.append(
            _cond(
                f"no_stick_slip{tag}",
                slip.present is False,
                slip.index,
                spec.stick_slip_threshold,
                "1",
                "max windowed velocity / v* (quarter lattice period window); fails when "
                f"noise-dominated (noise floor {slip.noise_floor:.3g} v*)",
            )
        )
    conds.extend(_path_conditions(res, d, spec, tag, found.slips))
    found.notes.append(_run_note(d.name, err, off, found.slips[-1][1]))
    return conds


@dataclass
class _Found:
    """What the runs measure beside their conditions: per-path slips, calibration offsets, notes."""

    notes: list[str]
    slips: list[tuple[str, PathSlips]] = field(default_factory=list)
    offsets: list[tuple[str, float]] = field(default_factory=list)






def _duration(t_end: float | None, nominal: Design, Ts: float, pred: SpecPrediction | None,
              notes: list[str]) -> float:
    """``t_end`` checked against ``Ts`` (default 10 slowest time constants), with notes on its length."""
    tau = pred.tau_slowest if pred is not None else math.inf
    if t_end is None:
        t_end = default_t_end(nominal, tau)
    elif not (isinstance(t_end, int | float) and math.isfinite(t_end) and t_end > 0):
        raise InputError("t_end", f"must be a positive number of seconds, got {t_end!r}")
    elif abs(round_to_samples(t_end, Ts) - t_end) > 1e-9 * t_end:
        raise InputError("t_end", f"{t_end:g} s must be a multiple of Ts = {Ts:g} s "
                         f"(e.g. {round_to_samples(t_end, Ts):.9g} s)")
    if math.isfinite(tau) and t_end < 5.0 * tau:
        notes.append(f"t_end = {t_end:.4g} s is shorter than 5 tau = {5 * tau:.4g} s (slowest closed-loop "
                     f"time constant tau = {tau:.4g} s): the stationary window may not be stationary")
    elif not math.isfinite(tau) and pred is not None:
        notes.append(f"the sampled loop is not stable (spectral radius {pred.spectral_radius:.6g} >= 1): "
                     "no time constant to size t_end by")
    return t_end


def _before_runs(design: Design, nominal: Design, runner: Runner, plan: list[tuple[Design, Any]], name: str,
                 robust: bool, t_end: float, notes: list[str]) -> list[Condition]:
    """Before the runs: the scan judged, the pre-flight (said), and the calibration offset's condition."""
    spec = design.spec_or_default
    need = scan_t_end(nominal)
    if t_end < need * (1.0 - 1e-9):
        notes.append(f"t_end = {t_end:.6g} s judges {judged_travel(nominal, t_end):.4g} nm of travel, less "
                     f"than spec scan_length = {spec.scan_length_limit(design):.4g} nm (needs t_end >= "
                     f"{need:.6g} s)")
    total = runner.preflight(f"validate {design.name}", plan)
    if total is not None:
        notes.append(_cost_note(nominal, total, len(plan), float(t_end)))
        if runner.progress:
            print(f"nanofb: validate {design.name}: {notes[-1]}", file=sys.stderr, flush=True)
    worst = worst_calibration_offset(design, name) if robust else 0.0
    if worst == 0:
        return []
    lim = spec.mean_error_limit(design)
    return [_cond("calibration_offset", worst <= lim, worst * 1e-9, lim * 1e-9, "m",
                  f"|eps| F_f(v*)/k_c = {worst:.3g} nm, largest over the uncertainty box (eps = Dk_c/k_c "
                  f"up to {abs(design.uncertainty.Dk_c) / design.plant.k_c:.3g}): a k_c error no causal "
                  "loop removes, vs spec mean_error_max")]


def validate_design(
    design: Design,
    *,
    controller: str | None = None,
    n_paths: int = 20,
    t_end: float | None = None,
    seed: int = 0,
    corners: bool = True,
    max_corners: int = 8,
    samples: int = 4,
    progress: bool = True,
    force: bool = False,
    scheduler: Any = None,
) -> ValidationResult:
    """Validate a design by simulation against its spec; see the module docstring for the conditions.

    Parameters
    ----------
    design : Design
        Its ``spec`` (or the default :class:`~nanofb.Spec`) is the judge.
    controller : str or None
        A controller name of :data:`nanofb.sim.CONTROLLERS` (e.g. the idealizations ``ideal``,
        ``analysis``); default the design's own choice (:func:`nanofb.sim.design_controller`).
    n_paths : int
        Paths per run.
    t_end : float or None
        Duration [s], a multiple of ``Ts``; statistics use the second half. Default ``10 tau`` of
        the slowest closed-loop time constant (at most 20 s).
    seed : int
    corners : bool
        Also run the corners of the uncertainty box (when the spec is robust).
    max_corners : int
    samples : int
        Seeded random plants inside the uncertainty box (when the spec is robust).
    progress : bool
    force : bool
        Run even when the cost pre-flight finds the runs absurdly long or large.
    scheduler : optional
        A Dask scheduler for the ensembles (:func:`nanofb.sim.simulate`); default local threads.

    Returns
    -------
    ValidationResult

    Raises
    ------
    DesignError
        A parameter outside the plausible ranges (:func:`nanofb._ranges.check_ranges`).
    InputError
        ``t_end`` not a multiple of ``Ts`` or too short for the stick-slip criterion.
    CostError
        The runs together exceed the pre-flight limits (:func:`nanofb.sim.check_cost`)
        and ``force`` is false.
    """
    check_ranges(design)
    spec = design.spec_or_default
    nominal = design.nominal()
    Ts = design.controller.sample_period
    entry = design_controller(**design.controller.choice()) if controller is None else controller
    notes: list[str] = []
    pred = _prediction(design, nominal, entry, controller, notes)
    t_end = _duration(t_end, nominal, Ts, pred, notes)
    robust = spec.is_robust(design)
    settings = RunSettings(n_paths=n_paths, t_end=float(t_end), seed=seed, progress=progress, force=force,
                           scheduler=scheduler)
    runner = Runner(settings)
    box = box_corners(design, max_corners=max_corners) if (corners and robust) else []
    inside = box_samples(design, samples, seed=seed) if robust else []
    designs = [nominal] + box + inside
    w = max(stick_slip_window(d) for d in designs)
    if not t_end / 2 > 9.0 * w / 8.0:
        raise InputError("t_end", f"must exceed {9.0 * w / 4.0:.3g} s: the stick-slip criterion needs the "
                         f"second half of the run longer than 9/8 of its window a/(4 v*) = {w:.3g} s")
    plan = [(d, entry) for d in designs]
    conds = _before_runs(design, nominal, runner, plan, getattr(entry, "name", entry), robust, t_end, notes)
    found = _Found(notes)
    lim_m, lim_s = spec.mean_error_limit(design), spec.sigma_x_limit(design)
    beside = ""
    if pred is not None:
        sx = "unstable" if pred.sigma_x_sampled is None else f"{pred.sigma_x_sampled:.3g} nm"
        beside = (f"; linear prediction: sampled loop ({pred.estimator}) {sx}, continuous "
                  f"{pred.sigma_x_continuous:.3g} nm")
    refused = _calibration_refusal(design, controller, robust and bool(box), force)
    judged, stopped = _judge_runs(runner, [nominal] if refused else designs, entry, spec, lim_m, lim_s,
                                  beside, notes, found)
    conds += judged + refused
    if refused and not stopped:
        stopped = (f"the uncertainty box is not simulated ({len(designs) - 1} runs): "
                   + "; ".join(c.brief() for c in refused)
                   + " in closed form (nanofb check): no loop of this structure survives the box; "
                   "--force (force=True) simulates it anyway")
    check = CheckResult(
        design=design.name, conditions=tuple(conds), margin=1.0, travel=design.motion.v_star * t_end * 1e-9
    )
    return ValidationResult(check=check, runs=runner.log, corners=len(box), samples=len(inside),
                            t_end=float(t_end), prediction=pred, notes=tuple(notes), robust=robust,
                            stopped=stopped, slips=tuple(found.slips),
                            calibration_offsets=tuple(found.offsets))


#: Closed-form calibration rows of ``nanofb check`` that refuse a box before its runs (docs/conditions.md).
CALIBRATION_REFUSAL = ("calibration_k_c", "calibration_lattice")


def _calibration_refusal(design: Design, controller: str | None, robust_box: bool,
                         force: bool) -> list[Condition]:
    """The failed :data:`CALIBRATION_REFUSAL` rows of a robust design run with its own estimator.

    The estimators infer the tip position through the nominal ``k_c`` and the law's lattice model;
    a box that these closed forms rule out for the design's loop structure (verified against the
    simulator within a factor 1.5, tests/test_calibration_simulated.py) diverges or breaks the spec at
    its corners, and simulating it can take many minutes of unresolved steps. ``[]`` with ``force``,
    another controller (e.g. the idealizations, which know ``x``), or no box.
    """
    if force or controller is not None or not robust_box:
        return []
    return list(check_design(design, only=CALIBRATION_REFUSAL).failed)


def _judge_runs(runner: Runner, designs: list[Design], entry: Any, spec: Any, lim_m: float, lim_s: float,
                beside: str, notes: list[str], found: _Found) -> tuple[list[Condition], str]:
    """Run each design (the nominal first) and judge it; stop at the first run whose every path failed.

    Returns the conditions and, when it stopped early, the line saying so (else ``""``); a note on
    the nominal run's friction law is appended to ``notes``.
    """
    nominal = designs[0]
    name = getattr(entry, "name", entry)
    conds: list[Condition] = []
    stopped = ""
    for i, d in enumerate(designs):
        tag = "" if d is nominal else f"@{d.name.split('[', 1)[-1].rstrip(']')}"
        res = runner.run(d, entry)
        if d is nominal:
            note = _friction_note(d, res.ds.attrs["n_paths"] - res.n_ok, int(res.ds.attrs["n_paths"]))
            if note is not None:
                notes.append(note)
        conds += _run_conditions(d, res, tag, name, spec, (lim_m, lim_s), beside if d is nominal else "",
                                 found)
        if res.n_ok == 0:  # every path failed: the design is refused, the other runs would say no more
            stopped = _stop_note(res, d, i, len(designs))
            break
    return conds, stopped


def _stop_note(res: Any, design: Design, index: int, n_runs: int) -> str:
    """The line of a validation stopped early: which run diverged, when its first path failed."""
    t = res.ds["failure_time"].values
    first = float(np.nanmin(t)) if np.isfinite(t).any() else math.nan
    which = "the nominal plant" if index == 0 else f"run {index + 1} of {n_runs}"
    left = n_runs - index - 1
    rest = f"; {left} further run{'s' if left != 1 else ''} not made" if left else ""
    return (f"stopped early: every path of {design.name!r} ({which}) failed ({res.status_counts()}; the "
            f"first at t = {first:.3g} s){rest}")


def _run_note(name: str, err: float, off: float, ps: PathSlips) -> str:
    """One run's slip measures and its mean error beside the calibration offset, for the output."""
    return (f"{name}: mean error {err:.3g} nm beside the calibration offset {off:.3g} nm; per path: "
            f"stick-slip index up to {ps.max_index:.3g} (noise floor {ps.noise_floor:.3g} v*), largest slip "
            f"{ps.max_slip_nm:.3g} nm, dissipation per site up to {ps.max_dissipation:.4g} nN nm (smooth "
            f"sliding {ps.dissipation_smooth:.4g})")


def _path_conditions(res: Any, d: Design, spec: Any, tag: str, out: list[tuple[str, PathSlips]]
                     ) -> list[Condition]:
    """The per-path stick-slip criterion and the slip bounds of one run (appends its PathSlips to ``out``)."""
    ps = path_slips_of(res, d, threshold=spec.stick_slip_threshold)
    out.append((d.name, ps))
    measures = (f"largest slip {ps.max_slip_nm:.3g} nm, dissipation per site up to {ps.max_dissipation:.4g} "
                f"nN nm (smooth sliding F_f(v*) a = {ps.dissipation_smooth:.4g} nN nm)")
    conds = []
    if spec.stick_slip == "forbid":
        verdict = ("fails: noise-dominated" if ps.present is None else
                   f"threshold + z f = {ps.detection_level:.3g}")
        conds.append(_cond(f"no_stick_slip_paths{tag}", ps.present is False, ps.max_index,
                           ps.detection_level, "1",
                           f"largest per-path windowed velocity / v* vs {verdict} (noise floor f = "
                           f"{ps.noise_floor:.3g} v* per path, z = {ps.z:.3g}); {measures}"))
    if spec.slip_max is not None:
        conds.append(_cond(f"slip_max{tag}", ps.max_slip_nm <= spec.slip_max, ps.max_slip_nm * 1e-9,
                           spec.slip_max * 1e-9, "m",
                           f"largest slip of any path vs spec slip_max; {measures}"))
    if spec.dissipation_max is not None:
        e = ps.max_dissipation
        conds.append(_cond(f"dissipation_max{tag}", e <= spec.dissipation_max, e * 1e-18,
                           spec.dissipation_max * 1e-18, "J",
                           f"largest energy dissipated per lattice site of any path vs spec dissipation_max; "
                           f"{measures}"))
    return conds

