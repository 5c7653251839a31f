"""Causal position estimators built from what an AFM measures, and the law's feed-forward switch.

A low layer: imports only ``nanofb._params``, numpy, scipy and (lazily) python-control; the
simulator (``nanofb.sim``, the per-sample reference implementations) and the analysis
(``nanofb.analysis.sampled_loop``) both build on it. Each choice is a frozen, self-validating
dataclass with

* ``coefficients(design, Ts=...)``: the numbers a per-sample implementation needs (a frozen
  dataclass with ``arrays()``: plain float64 arrays) and, for ``direct`` and ``kalman``, its
  vectorized ``update`` (the reference the compiled kernel reproduces);
* ``linear_model(design, Ts=..., theta=...)``: its discrete linear state-space at lattice
  phase(s) ``theta`` (:class:`LinearEstimator`, ``.statespace()`` gives python-control's).

See ``docs/estimators.md``.
"""

from __future__ import annotations

from typing import Any

from .._params import DesignError
from ._base import INPUTS as INPUTS
from ._base import EstimatorChoice as EstimatorChoice
from ._base import LinearEstimator as LinearEstimator
from ._base import position_reading as position_reading
from ._direct import Direct as Direct
from ._direct import DirectCoefficients as DirectCoefficients
from ._direct import Ideal as Ideal
from ._direct import NoCoefficients as NoCoefficients
from ._discretize import SampledTip as SampledTip
from ._discretize import sample_tip as sample_tip
from ._discretize import tip_matrices as tip_matrices
from ._discretize import zoh_ramp_noise as zoh_ramp_noise
from ._kalman import Kalman as Kalman
from ._kalman import KalmanCoefficients as KalmanCoefficients
from ._kalman import sampled_model as sampled_model
from ._law import FeedbackLaw as FeedbackLaw
from ._law import LawCoefficients as LawCoefficients
from ._loop_maps import LoopMaps as LoopMaps
from ._loop_maps import actuator as actuator
from ._loop_maps import closed_loop_maps as closed_loop_maps
from ._loop_maps import continuous_max_real as continuous_max_real
from ._loop_maps import dlyap_balanced as dlyap_balanced
from ._loop_maps import frozen_maps as frozen_maps
from ._loop_maps import frozen_radius as frozen_radius
from ._loop_maps import lattice_orbit as lattice_orbit
from ._loop_maps import settled_map as settled_map
from ._loop_maps import spectral_radius as spectral_radius
from ._paper import PaperWindow as PaperWindow
from ._paper import PaperWindowCoefficients as PaperWindowCoefficients
from ._registry import ESTIMATOR_ENTRIES as ESTIMATOR_ENTRIES
from ._registry import LINEAR_MODEL as LINEAR_MODEL
from ._registry import EstimatorEntry as EstimatorEntry
from ._registry import implementations as implementations
from ._registry import load_implementation as load_implementation
from ._registry import register_estimator as register_estimator

#: Estimator choices by the name a design selects them with (``controller.estimator``), a view of
#: :data:`ESTIMATOR_ENTRIES` (the entries with a choice class of their own, no options bound).
#: ``ideal`` is a labelled idealization (``realizable = False``) that a design may not choose.
ESTIMATORS: dict[str, type[EstimatorChoice]] = {
    name: e.choice for name, e in ESTIMATOR_ENTRIES.items() if e.choice is not None and not e.choice_options
}


def estimator_choice(estimator: str | EstimatorChoice, **params: Any) -> EstimatorChoice:
    """An estimator choice from a name of :data:`ESTIMATORS` (with its parameters) or an instance.

    Parameters
    ----------
    estimator : str or EstimatorChoice
        ``"paper"``, ``"direct"``, ``"kalman"``, ``"ideal"`` (``"analysis"`` is ``ideal`` once its
        initial error has decayed), or an instance (then ``params`` must be empty).
    **params
        Fields of the chosen class, e.g. ``tau=0.01`` for ``direct``.

    Returns
    -------
    EstimatorChoice

    Examples
    --------
    >>> from nanofb.estimators import estimator_choice
    >>> estimator_choice("direct", tau=0.01).label()
    'direct(tau=0.01)'
    """
    if isinstance(estimator, EstimatorChoice):
        if params:
            raise TypeError("pass parameters with an estimator name, not with an instance")
        return estimator
    name = "ideal" if estimator == "analysis" else estimator
    if name not in ESTIMATORS:
        raise DesignError(
            "controller.estimator", f"unknown estimator {estimator!r}; known: {', '.join(ESTIMATORS)}"
        )
    return ESTIMATORS[name](**params)


__all__ = [
    "ESTIMATORS",
    "ESTIMATOR_ENTRIES",
    "EstimatorEntry",
    "LINEAR_MODEL",
    "implementations",
    "load_implementation",
    "register_estimator",
    "INPUTS",
    "Direct",
    "DirectCoefficients",
    "EstimatorChoice",
    "FeedbackLaw",
    "Ideal",
    "Kalman",
    "KalmanCoefficients",
    "LawCoefficients",
    "LinearEstimator",
    "NoCoefficients",
    "PaperWindow",
    "PaperWindowCoefficients",
    "SampledTip",
    "estimator_choice",
    "position_reading",
    "sample_tip",
    "sampled_model",
    "tip_matrices",
    "zoh_ramp_noise",
]
