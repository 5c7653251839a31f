"""``nanofb validate``: the nonlinear simulator against the linear predictions of a design.

For the design (and each corner of its uncertainty box) an ensemble is run and
these conditions are evaluated, in the same :class:`~nanofb.check.Condition`
form as ``nanofb check``:

``no_divergence``
    every path reached ``t_end`` (lhs: failed paths, rhs: 1, relation ``<``).
``mean_error``
    ``|E(x) - x*|`` over the stationary window (second half) against the
    linear prediction 0 (integral action removes any constant offset), within
    ``3 SE + atol``; ``atol`` defaults to ``a/20``.
``sigma_x`` (nominal run only)
    ``|sigma_x,sim / sigma_x,lin - 1|`` within ``3 SE_rel + rtol`` (``rtol``
    default 0.2), where ``sigma_x,lin`` solves the Lyapunov equation of the
    derived error system with ``k_I``. Corners are not compared: their
    linearization is time-periodic and the frozen-time covariance is not the
    stationary one.
``no_stick_slip``
    stick-slip index (see :class:`~nanofb.validate.StickSlip`) below 2.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields, replace
from typing import Any

from .._inputs import InputError
from .._params import Design, DesignError, Uncertainty
from .._ranges import check_ranges
from ..analysis import settled_loop_map
from ..check import CheckResult, Condition, check_design, check_table_html
from ..sim import MIN_STATIONARY_PATHS
from ._metrics import STICK_SLIP_THRESHOLD, linear_prediction, stick_slip, stick_slip_window
from ._runs import Runner, RunSettings

__all__ = ["ValidationResult", "validate_design", "box_corners"]

_SRC = "nanofb: nanofb/validate/_validate.py"


@dataclass(frozen=True)
class ValidationResult:
    """Result of :func:`validate_design`: a :class:`CheckResult` plus the runs."""

    check: CheckResult
    runs: list[dict[str, Any]]
    corners: int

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
        d["runs"] = self.runs
        return d

    def _repr_html_(self) -> str:
        """Jupyter: the conditions table of the runs, pass/fail coloured."""
        verdict = "VALIDATED" if self.all_passed else "NOT validated"
        return check_table_html(self.check, title=f"nanofb validate: {self.check.design} ({verdict}; "
                                                  f"{self.corners} uncertainty corners)")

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


def validate_design(
    design: Design,
    *,
    controller: str = "paper",
    n_paths: int = 20,
    t_end: float = 20.0,
    seed: int = 0,
    rtol: float = 0.2,
    atol: float | None = None,
    corners: bool = True,
    max_corners: int = 8,
    progress: bool = True,
    force: bool = False,
) -> ValidationResult:
    """Validate a design by simulation; see the module docstring for the conditions.

    Parameters
    ----------
    design : Design
    controller : str
        Estimator realization (``paper``, ``analysis``, ``ideal``).
    n_paths : int
        Paths per run.
    t_end : float
        Duration [s]; statistics use the second half.
    seed : int
    rtol : float
        Model tolerance on sigma_x relative to the linear prediction.
    atol : float or None
        Model tolerance on the mean error [nm]; default ``a/20``.
    corners : bool
        Also run the corners of the uncertainty box.
    max_corners : int
    progress : bool
    force : bool
        Run even when the cost pre-flight finds the runs absurdly long or large.

    Returns
    -------
    ValidationResult

    Raises
    ------
    DesignError
        A parameter outside the plausible ranges (:func:`nanofb._ranges.check_ranges`).
    CostError
        The runs together exceed the pre-flight limits (:func:`nanofb.sim.check_cost`)
        and ``force`` is false.
    """
    check_ranges(design)
    settings = RunSettings(n_paths=n_paths, t_end=t_end, seed=seed, progress=progress, force=force)
    runner = Runner(settings)
    nominal = design.nominal()
    atol = design.plant.a / 20.0 if atol is None else atol
    designs = [nominal] + (box_corners(design, max_corners=max_corners) if corners else [])
    w = max(stick_slip_window(d) for d in designs)
    if not t_end / 2 > 9.0 * w / 8.0:
        raise InputError("t_end", f"must exceed {9.0 * w / 4.0:.3g} s: the stick-slip criterion needs the "
                         f"second half of the run longer than 9/8 of its window a/(4 v*) = {w:.3g} s")
    runner.preflight(f"validate {design.name}", [(d, controller) for d in designs])
    lin = linear_prediction(nominal)
    conds: list[Condition] = []
    for d in designs:
        res = runner.run(d, controller)
        tag = "" if d is nominal else f"@{d.name.split('[', 1)[-1].rstrip(']')}"
        failed = res.ds.attrs["n_paths"] - res.n_ok
        conds.append(
            _cond(
                f"no_divergence{tag}",
                failed == 0,
                failed,
                1,
                "paths",
                f"paths that failed ({res.status_counts()}){_hot_tip_hint(d, controller) if failed else ''}",
            )
        )
        if res.n_ok < MIN_STATIONARY_PATHS:
            continue
        st = res.stationary()
        err, se = st["mean_error_nm"], st["mean_error_se_nm"]
        conds.append(
            _cond(
                f"mean_error{tag}",
                abs(err) <= 3 * se + atol,
                abs(err) * 1e-9,
                (3 * se + atol) * 1e-9,
                "m",
                "stationary |E(x) - x*| vs linear prediction 0",
            )
        )
        if d is nominal:
            s_lin = lin["sigma_x_full_nm"]
            if math.isfinite(s_lin) and s_lin > 0:
                rel = abs(st["sigma_x_nm"] / s_lin - 1.0)
                tol = 3 * st["sigma_x_se_nm"] / s_lin + rtol
                text = f"sigma_x sim {st['sigma_x_nm']:.3g} nm vs Lyapunov {s_lin:.3g} nm"
            else:
                rel, tol = math.nan, rtol
                text = (f"sigma_x sim {st['sigma_x_nm']:.3g} nm; no Lyapunov variance to compare with "
                        "(the nominal linearization is not stable)")
            conds.append(_cond("sigma_x", rel <= tol, rel, tol, "1", text))
        slip = stick_slip(res, d)
        conds.append(
            _cond(
                f"no_stick_slip{tag}",
                slip.present is False,
                slip.index,
                STICK_SLIP_THRESHOLD,
                "1",
                "max windowed velocity / v* (quarter lattice period window); fails when "
                f"noise-dominated (noise floor {slip.noise_floor:.3g} v*)",
            )
        )
    check = CheckResult(
        design=design.name, conditions=tuple(conds), margin=1.0, travel=design.motion.v_star * t_end * 1e-9
    )
    return ValidationResult(check=check, runs=runner.log, corners=len(designs) - 1)
