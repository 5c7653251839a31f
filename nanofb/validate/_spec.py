"""A design's spec as the simulation judges it: the confidence rule, the linear prediction, the duration.

The confidence rule (docs/design.md). A stationary statistic ``s`` estimated from ``n`` paths with
standard error ``se`` meets its spec limit ``L`` when the one-sided 95 % upper confidence bound
``s + Z95 * se`` is at most ``L`` (``Z95 = 1.645``, the normal quantile: the path means and spreads
of ``n >= 8`` independent paths are close to normal). The stick-slip index must stay below its
threshold on every run (no confidence bound: it is a maximum over the window).

The duration. The slowest closed-loop time constant ``tau = -Ts / ln(rho)`` comes from the sampled
loop's spectral radius ``rho`` (:func:`nanofb.analysis.sampled_loop`, the design's estimator); the
statistics use the second half of a run, so a run should last at least ``10 tau`` (the stationary
window starts after ``5 tau``, when an initial error has decayed by ``e^-5``), and at least
``4 a/v*``, so that the stationary window spans two lattice periods (the stick-slip criterion then
sees every lattice phase twice), and at least ``2 scan_length / v*``, so that the stationary window
spans the travel the spec judges (``[spec] scan_length``, default ``20 a``: ``40 a/v*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._params import Design
from ..analysis import sampled_loop
from ._metrics import linear_prediction, stick_slip_window

__all__ = ["Z95", "SpecPrediction", "spec_prediction", "default_t_end", "round_to_samples", "upper_bound",
           "scan_t_end", "judged_travel"]

#: One-sided 95 % normal quantile of the confidence rule.
Z95 = 1.6448536269514722
#: A default duration is at most this long [s] (a longer one is warned about, not run).
MAX_DEFAULT_T_END = 20.0


def upper_bound(value: float, se: float) -> float:
    """The one-sided 95 % upper confidence bound ``|value| + Z95 * se``."""
    return abs(float(value)) + Z95 * float(se)


@dataclass(frozen=True)
class SpecPrediction:
    """The linear predictions a validation compares with (nominal plant, the design's estimator).

    Attributes
    ----------
    sigma_x_sampled : float or None
        Sample-instant ``sigma_x`` [nm] of the linearized sampled loop (``dlyap``); ``None`` when unstable.
    sigma_x_continuous : float
        ``sigma_x`` [nm] of the continuous error system with ``k_I`` (Lyapunov; ``nan`` if unstable).
    spectral_radius : float
        Largest frozen-phase spectral radius of the sampled loop.
    tau_slowest : float
        Slowest closed-loop time constant ``-Ts/ln(rho)`` [s] (``inf`` when ``rho >= 1``).
    estimator : str
        Label of the estimator analysed.
    """

    sigma_x_sampled: float | None
    sigma_x_continuous: float
    spectral_radius: float
    tau_slowest: float
    estimator: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (nm and s)."""
        def fin(v: float | None) -> float | None:
            return v if v is not None and math.isfinite(v) else None

        return {"sigma_x_sampled_nm": fin(self.sigma_x_sampled),
                "sigma_x_continuous_nm": fin(self.sigma_x_continuous),
                "spectral_radius": fin(self.spectral_radius), "tau_slowest_s": fin(self.tau_slowest),
                "estimator": self.estimator}


def spec_prediction(design: Design, *, estimator: str | None = None, n_phases: int = 8) -> SpecPrediction:
    """The sampled and continuous linear predictions of ``design.nominal()`` (see :class:`SpecPrediction`).

    ``estimator`` overrides the design's (``ideal``, ``analysis``: the idealizations ``validate
    --controller`` runs); its options then take their defaults.
    """
    nominal = design.nominal()
    c = nominal.controller
    params = c.estimator_params() if estimator in (None, c.estimator) else {}
    r = sampled_loop(nominal, estimator=estimator or c.estimator, feedforward=c.feedforward,
                     n_phases=n_phases, periodic=False, **params)
    rho = r.spectral_radius
    tau = -r.Ts / math.log(rho) if 0.0 < rho < 1.0 else (0.0 if rho == 0.0 else math.inf)
    return SpecPrediction(sigma_x_sampled=r.sigma_x,
                          sigma_x_continuous=linear_prediction(nominal)["sigma_x_full_nm"],
                          spectral_radius=rho, tau_slowest=tau, estimator=r.estimator)


def round_to_samples(t: float, Ts: float) -> float:
    """``t`` rounded up to a whole number of samples ``Ts`` (at least one)."""
    n = max(1, math.ceil(t / Ts - 1e-9))
    return n * Ts


def scan_t_end(design: Design) -> float:
    """``2 scan_length / v*`` [s]: the shortest run whose stationary half spans the spec's scan length."""
    return 2.0 * design.spec_or_default.scan_length_limit(design) / design.motion.v_star


def judged_travel(design: Design, t_end: float) -> float:
    """Travel of ``x*`` over the stationary window (second half) of a run of ``t_end`` [nm]."""
    return 0.5 * design.motion.v_star * t_end


def default_t_end(design: Design, tau: float) -> float:
    """``max(10 tau, 4 a/v*, 2 scan_length/v*)``, rounded up to a multiple of ``Ts``.

    ``10 tau`` is capped at :data:`MAX_DEFAULT_T_END`; the travel floors are not (the spec states them).
    """
    # 4 a/v*: two lattice periods in the stationary half; 2 scan_length/v*: the scan judged
    floor = max(16.0 * stick_slip_window(design), scan_t_end(design))
    t = max(10.0 * tau if math.isfinite(tau) else MAX_DEFAULT_T_END, floor)
    return round_to_samples(min(t, max(MAX_DEFAULT_T_END, floor)), design.controller.sample_period)
