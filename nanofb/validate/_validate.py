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
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from .._inputs import InputError
from .._params import Design, DesignError, Spec, Uncertainty
from .._ranges import check_ranges
from ..analysis import sampled_cost_note, settled_loop_map
from ..check import CheckResult, Condition, check_design
from ..html import check_table_html
from ..sim import MIN_STATIONARY_PATHS, SimResult, design_controller
from ._metrics import stick_slip, stick_slip_window
from ._runs import Runner, RunSettings
from ._spec import Z95, SpecPrediction, default_t_end, round_to_samples, spec_prediction, upper_bound

__all__ = ["ValidationResult", "validate_design", "box_corners", "box_samples"]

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


def box_corners(design: Design, *, max_corners: int = 16) -> list[Design]:
    """Designs at the corners of the uncertainty box ``nominal + [-|D|, |D|]``.

    Only the non-zero offsets are varied; at most ``max_corners`` corners are
    returned (all of them when there are few enough, else the two extreme
    diagonals and alternating sign patterns, deterministically).
    """
    if design.uncertainty is None:
        return []
    u = design.uncertainty
    keys = [f.name for f in fields(Uncertainty) if getattr(u, f.name) != 0]
    signs = list(itertools.product((1.0, -1.0), repeat=len(keys)))
    if len(signs) > max_corners:
        step = len(signs) / max_corners
        signs = [signs[int(i * step)] for i in range(max_corners)]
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
                    beside: str) -> list[Condition]:
    """The spec's conditions on one run: no divergence, mean error, sigma_x and (if forbidden) stick-slip.

    ``limits`` are the spec's mean-error and sigma_x limits [nm]; ``beside`` the linear prediction's
    text for the sigma_x row (of the nominal plant's run).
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
    conds.append(_cond(f"mean_error{tag}", ub <= lim_m, ub * 1e-9, lim_m * 1e-9, "m",
                       f"|E(x) - x*| = {abs(err):.3g} nm + {Z95:.3g} SE ({se:.2g} nm) vs spec "
                       f"mean_error_max; linear prediction 0 nm"))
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
    return conds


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
    runner.preflight(f"validate {design.name}", [(d, entry) for d in designs])
    lim_m, lim_s = spec.mean_error_limit(design), spec.sigma_x_limit(design)
    beside = ""
    if pred is not None:
        sx = "unstable" if pred.sigma_x_sampled is None else f"{pred.sigma_x_sampled:.3g} nm"
        beside = (f"; linear prediction: sampled loop ({pred.estimator}) {sx}, continuous "
                  f"{pred.sigma_x_continuous:.3g} nm")
    conds, stopped = _judge_runs(runner, designs, entry, spec, lim_m, lim_s, beside, notes)
    check = CheckResult(
        design=design.name, conditions=tuple(conds), margin=1.0, travel=design.motion.v_star * t_end * 1e-9
    )
    return ValidationResult(check=check, runs=runner.log, corners=len(box), samples=len(inside),
                            t_end=float(t_end), prediction=pred, notes=tuple(notes), robust=robust,
                            stopped=stopped)


def _judge_runs(runner: Runner, designs: list[Design], entry: Any, spec: Any, lim_m: float, lim_s: float,
                beside: str, notes: list[str]) -> tuple[list[Condition], str]:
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
        conds += _run_conditions(d, res, tag, name, spec, (lim_m, lim_s), beside if d is nominal else "")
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
    return (f"stopped early: every path of {design.name!r} ({which}) failed ({res.status_counts()}; the "
            f"first at t = {first:.3g} s); {left} further run{'s' if left != 1 else ''} not made")

