"""The sampled-data conditions: ``sampled_loop_stable`` and ``settled_loop_map_stable``.

Part of every :func:`~nanofb.check.check_design` (and so of ``nanofb check``,
:func:`~nanofb.check.assert_design_ok`, the tuner and the report). The one-sample maps they
judge are assembled below this layer, in ``nanofb.estimators._loop_maps``, the same maps that
:func:`nanofb.analysis.sampled_loop` analyses (docs/conditions.md):

``sampled_loop_stable``
    the spectral radius of the linearized sampled loop as the design's controller runs it
    (its estimator, feed-forward switch and ``Ts``; 8 frozen lattice phases) below 1. Not
    evaluated for the paper's window filter with ``T/Ts >`` :data:`MAX_WINDOW_TAPS`
    (:func:`sampled_cost_note` says why; the CLI prints it under the table).
``sampled_gain_margin``, ``sampled_phase_margin``, ``sampled_disk_margin`` (only where the
    ``[spec]`` sets ``gain_margin_min``, ``phase_margin_min``, ``disk_margin_min``)
    the required margin below the worst over 8 frozen lattice phases of the same loop broken at the
    plant input (:mod:`._margins`); not evaluated where ``sampled_loop_stable`` is not.
``settled_loop_map_stable`` (only where ``weak_noise_velocity`` fails: a hot tip)
    the spectral radius of the settled-tip map (the tip settles within a sample, the loop grows
    by about ``k_x/k_c`` per sample) below 1.
"""

from __future__ import annotations

import math

import numpy as np

from .._params import Design
from ..estimators import FeedbackLaw, estimator_choice, frozen_radius, settled_map
from ._margins import margin_conditions
from ._result import Condition

__all__ = ["sampled_conditions", "sampled_cost_note", "MAX_WINDOW_TAPS", "N_SAMPLED_PHASES"]

#: Largest ``T/Ts`` of the paper's window filter analysed: its sampled loop has ``T/Ts + 5`` states,
#: and each frozen phase costs an eigen-decomposition of that size (``T/Ts = 2000`` takes minutes).
MAX_WINDOW_TAPS = 400

#: Frozen lattice phases over a period at which ``sampled_loop_stable`` is judged.
N_SAMPLED_PHASES = 8

_DOC = "nanofb: docs/conditions.md#"


def _cond(name: str, rho: float, desc: str, anchor: str) -> Condition:
    return Condition(name=name, passed=bool(rho < 1.0), lhs=float(rho), rhs=1.0, unit="1",
                     ratio=float(rho), source=_DOC + anchor, relation="<", gain_dependent=True,
                     description=desc)


def sampled_cost_note(design: Design) -> str | None:
    """Why the sampled analysis of ``design``'s controller is not computed (too costly), or ``None``."""
    c = design.controller
    taps = c.T / c.sample_period
    if c.estimator == "paper" and taps > MAX_WINDOW_TAPS:
        which = "sampled_loop_stable" + (" and the spec's sampled margins"
                                         if design.spec_or_default.margin_limits() else "")
        return (f"{which} not evaluated: the paper window's T/Ts = {taps:.0f} samples make the "
                f"sampled analysis an eigenproblem of {taps + 5:.0f} states per lattice phase (more than "
                f"{MAX_WINDOW_TAPS} + 5); nanofb validate judges this design by simulation")
    return None


def sampled_conditions(design: Design, *, weak_noise_velocity: bool = True) -> tuple[Condition, ...]:
    """The conditions of the module docstring for ``design`` (nominal controller, true plant).

    Parameters
    ----------
    design : Design
    weak_noise_velocity : bool
        Whether the condition ``weak_noise_velocity`` passed (when not, the settled-tip map is added).

    Returns
    -------
    tuple of Condition
    """
    c = design.controller
    out: list[Condition] = []
    if sampled_cost_note(design) is None:
        out.append(_loop_condition(design))
    if sampled_cost_note(design) is None:
        out.extend(margin_conditions(design))
    if not weak_noise_velocity:
        A, _ = settled_map(design, c.sample_period)
        rho = float(np.max(np.abs(np.linalg.eigvals(A))))
        out.append(_cond("settled_loop_map_stable", rho,
                         f"hot tip (weak_noise_velocity fails): the settled-tip map grows by "
                         f"{rho:.4g} per sample (k_x/k_c = {c.k_x / design.plant.k_c:.3g})",
                         "settled-loop-map-stable"))
    return tuple(out)


def _loop_condition(design: Design) -> Condition:
    c = design.controller
    choice = estimator_choice(c.estimator, **c.estimator_params())
    Ts = c.sample_period
    # extreme plants (F_f1 -> 0, say) overflow the matrix exponentials: the radius is then inf/nan,
    # and the condition fails (nan is not < 1), which is the answer, not a warning
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        law = FeedbackLaw(feedforward=c.feedforward)
        radius, _ = frozen_radius(design, choice, law, Ts, N_SAMPLED_PHASES)
    rho = float(np.max(radius))
    tau = -Ts / math.log(rho) if 0 < rho < 1 else math.inf
    return _cond("sampled_loop_stable", rho,
                 f"spectral radius {rho:.9g} of the sampled loop ({choice.label()}, feed-forward "
                 f"{'on' if c.feedforward else 'off'}, Ts = {Ts:.4g} s) over {N_SAMPLED_PHASES} lattice "
                 f"phases; slowest time constant {tau:.4g} s", "sampled-loop-stable")
