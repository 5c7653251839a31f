"""Numeric analysis: regions, robustness, Floquet, covariance, gain design.

``robust_hurwitz_min`` (the exact worst case over the uncertainty box) lives in
:mod:`nanofb.symbolic`, below ``check``, which uses it too; it is re-exported here.
"""

# check_sampled: the former name of check_design with the sampled conditions (now always in it)
from ..check import check_design as check_sampled  # noqa: F401
from ..check import sampled_conditions as sampled_conditions
from ..check import sampled_cost_note as sampled_cost_note
from ..estimators import LoopMaps as LoopMaps
from ..estimators import closed_loop_maps as closed_loop_maps
from ..estimators import lattice_orbit as lattice_orbit
from ..symbolic import robust_hurwitz_min as robust_hurwitz_min
from ._control import ESTIMATOR_SYSTEMS as ESTIMATOR_SYSTEMS
from ._control import SIGNAL_UNITS as SIGNAL_UNITS
from ._control import closed_loop_system as closed_loop_system
from ._control import controller_system as controller_system
from ._control import estimator_system as estimator_system
from ._control import law_system as law_system
from ._control import loop_transfer as loop_transfer
from ._control import plant_system as plant_system
from ._control import sampled_law_system as sampled_law_system
from ._control import sampled_plant_system as sampled_plant_system
from ._covariance import CovarianceResult as CovarianceResult
from ._covariance import PeriodicResult as PeriodicResult
from ._covariance import periodic_response as periodic_response
from ._covariance import stationary_covariance as stationary_covariance
from ._curves import Curve as Curve
from ._design_objectives import OBJECTIVES as OBJECTIVES
from ._design_objectives import Objective as Objective
from ._design_objectives import register_objective as register_objective
from ._floquet import FLOQUET_METHODS as FLOQUET_METHODS
from ._floquet import FloquetResult as FloquetResult
from ._floquet import floquet as floquet
from ._floquet import floquet_from_matrix as floquet_from_matrix
from ._floquet import frozen_hurwitz_min as frozen_hurwitz_min
from ._floquet import monodromy as monodromy
from ._floquet import periodic_matrix as periodic_matrix
from ._gain_design import ConditionMargin as ConditionMargin
from ._gain_design import GainDesignResult as GainDesignResult
from ._gain_design import design_gains as design_gains
from ._lattice_orbit import SlideForce as SlideForce
from ._lattice_orbit import slide_force as slide_force
from ._monte_carlo import MonteCarloRobust as MonteCarloRobust
from ._monte_carlo import monte_carlo_robust as monte_carlo_robust
from ._robust_margin import RobustMargin as RobustMargin
from ._robust_margin import robust_margin as robust_margin
from ._robust_margin import uncertainty_scale_margin as uncertainty_scale_margin
from ._sampled import SettledLoopMap as SettledLoopMap
from ._sampled import settled_loop_map as settled_loop_map
from ._sampled_loop import SampledLoopResult as SampledLoopResult  # noqa: E402
from ._sampled_loop import sampled_loop as sampled_loop  # noqa: E402
from ._sampled_region import SAMPLED_AXES as SAMPLED_AXES  # noqa: E402
from ._sampled_region import SampledRegionResult as SampledRegionResult  # noqa: E402
from ._sampled_region import sampled_region as sampled_region  # noqa: E402
from ._stability_region import FloquetRegion as FloquetRegion
from ._stability_region import RegionResult as RegionResult
from ._stability_region import axis_values as axis_values
from ._stability_region import stability_region as stability_region
from ._statespace import ErrorRealization as ErrorRealization
from ._statespace import error_realization as error_realization
from ._statespace import scaled_eigvals as scaled_eigvals
