"""``check_design`` and ``assert_design_ok``: evaluate every condition of a design.

The one gate: ``nanofb check``, :func:`assert_design_ok`, the tuner, the report and the
gain design all call :func:`check_design`, which judges the continuous conditions
(:mod:`._conditions`) and the sampled loop as the design's controller runs it (:mod:`._sampled`).
"""

from __future__ import annotations

import os

from .._inputs import parse_margin, parse_travel, resolve_design
from .._params import Design
from ._conditions import condition_names, evaluate_condition
from ._result import CheckResult
from ._sampled import sampled_conditions

__all__ = ["check_design", "assert_design_ok", "DEFAULT_DURATION", "default_travel", "WINDOW_CONDITIONS"]

#: Conditions on the paper's window filter (its filtering, algebraic loop, DC gain, lattice
#: tracking and window noise): evaluated only for ``controller.estimator = "paper"``. The causal
#: ``direct`` and ``kalman`` estimators are judged by the sampled analysis instead
#: (``sampled_loop_stable``, which :func:`check_design` evaluates for every estimator).
WINDOW_CONDITIONS = frozenset({"filtering", "estimator_loop_well_posed", "filter_dc_gain",
                               "filter_lattice_tracking", "measurement_noise"})

#: Duration [s] whose travel ``v_star * DEFAULT_DURATION`` the travel-dependent
#: conditions use unless told otherwise (the paper's runs are this long at most).
DEFAULT_DURATION = 20.0


#: Conditions derived for the paper's law with its lattice feed-forward ``F_f2 sin(2 pi xhat/a)``
#: (the exact robust error system and the lattice-phase drift of the feed-forward over the travel);
#: a design with ``feedforward = false`` has no lattice model to drift and an uncancelled lattice,
#: which ``calibration_lattice`` (Prandtl-Tomlinson on the stiffest true lattice) and the sampled
#: loop judge instead (docs/conditions.md).
FEEDFORWARD_CONDITIONS = ("uncertainty_delta_x_exact", "kI_robust_exact", "lattice_mismatch_travel")


def default_travel(design: Design) -> float:
    """Default travel [nm]: the spec's ``scan_length`` (default ``20 a``) when the design has a
    ``[spec]``, else ``v_star * DEFAULT_DURATION`` (the paper's runs)."""
    if design.spec is not None:
        return design.spec.scan_length_limit(design)
    return design.motion.v_star * DEFAULT_DURATION


def check_design(
    design: Design, *, margin: float = 10.0, travel: float | None = None, sampled: bool = True,
    only: tuple[str, ...] | None = None,
) -> CheckResult:
    """Evaluate every condition of ``design``: the continuous ones and the sampled loop's.

    ``nanofb check`` prints exactly this result (the same rows, in the same order).

    Parameters
    ----------
    design : Design
        The design; the uncertainty conditions are evaluated only if it has an
        uncertainty section, the window-filter ones (:data:`WINDOW_CONDITIONS`) only
        for the ``paper`` estimator, ``weak_noise_velocity`` (needed to linearize ``ln v``) only
        where the friction law is nonlinear (``[plant] friction`` other than ``linear``).
    margin : float, optional
        How many times smaller the left side of a ``"<<"`` condition must be
        (>= 1, default 10).
    travel : float, optional
        Intended travel [nm] for the travel-dependent conditions (lattice phase
        drift); default :func:`default_travel`.
    sampled : bool, optional
        Include the sampled-loop conditions (``sampled_loop_stable``, and
        ``settled_loop_map_stable`` for a hot tip; default True). ``False`` leaves out their
        eigenproblems: only for a fast screen whose result is checked again in full (the gain
        design's grid); it is not the gate.
    only : tuple of str, optional
        Evaluate only these of the applicable continuous conditions (no sampled ones): a cheap
        pre-screen (the design search's), not the gate.

    Returns
    -------
    CheckResult

    Raises
    ------
    InputError
        For an unusable ``margin`` or ``travel`` (a :class:`~nanofb.DesignError`).

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.check import check_design
    >>> result = check_design(PRESETS["paper-feedback"])
    >>> result["kI_nominal"].passed
    True
    """
    if not isinstance(design, Design):
        raise TypeError(f"check_design expects a Design, got {type(design).__name__}")
    margin = parse_margin(margin)
    travel = default_travel(design) if travel is None else parse_travel(travel)
    # the calibration conditions need the law's structure and the spec's mean-error limit
    values = {**design.values(), "ff": float(design.controller.feedforward),
              "mean_error_max": design.spec_or_default.mean_error_limit(design)}
    names = condition_names(uncertain=design.uncertainty is not None)
    if design.controller.estimator != "paper":
        names = tuple(n for n in names if n not in WINDOW_CONDITIONS)
    if not design.controller.feedforward:  # the paper's law with its lattice feed-forward: not this loop
        names = tuple(n for n in names if n not in FEEDFORWARD_CONDITIONS)
    if design.plant.friction == "linear":  # friction linear at every velocity: no ln v to linearize
        names = tuple(n for n in names if n != "weak_noise_velocity")
    if only is not None:
        names, sampled = tuple(n for n in names if n in only), False
    conditions = tuple(
        evaluate_condition(n, values, margin=margin, travel=float(travel)) for n in names
    )
    if sampled:
        wnv = next((c for c in conditions if c.name == "weak_noise_velocity"), None)
        conditions += sampled_conditions(design, weak_noise_velocity=wnv is None or wnv.passed)
    return CheckResult(design=design.name, conditions=conditions, margin=margin, travel=travel * 1e-9)


def assert_design_ok(
    design_or_path: Design | str | os.PathLike[str], *, margin: float = 10.0, travel: float | None = None
) -> CheckResult:
    """Assert that a design meets every condition (for a user's own test suite).

    Parameters
    ----------
    design_or_path : Design, path or ``"preset:NAME"``
        The design, or a design file to load.
    margin, travel : float, optional
        As for :func:`check_design`, whose every condition (the sampled ones included) is
        judged: this passes exactly when ``nanofb check`` exits 0.

    Returns
    -------
    CheckResult
        When every condition passes.

    Raises
    ------
    AssertionError
        Listing each failed condition with both sides, the ratio and its source.

    Examples
    --------
    >>> from nanofb.check import assert_design_ok
    >>> assert_design_ok("preset:paper-feedback")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    AssertionError: design 'paper-feedback' fails ... condition(s):...
    """
    __tracebackhide__ = True  # pytest: the failure shows at the caller's line, not in here
    design = resolve_design(design_or_path)
    result = check_design(design, margin=margin, travel=travel)
    if not result.all_passed:
        lines = [f"design {result.design!r} fails {len(result.failed)} condition(s):"]
        for c in result.failed:
            lhs, rhs, unit = c.shown
            unit = "" if unit == "1" else f" {unit}"  # a ratio: no unit to name
            lines.append(f"  {c.name}: {lhs:.4g} {c.relation} {rhs:.4g}{unit} does not hold "
                         f"(ratio {c.ratio:.3g}, margin {result.margin:g}; {c.citation})")
        raise AssertionError("\n".join(lines))
    return result
