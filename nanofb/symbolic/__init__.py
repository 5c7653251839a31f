"""Symbolic layer: the closed-loop error system, Routh arrays, covariances, the conditions' sides.

Every expression is derived by sympy from the model equations; numeric code
obtains them through cached ``lambdify`` (:func:`numeric_function`). The
derivations are memoized on disk (:func:`disk_cached`, ``$NANOFB_CACHE_DIR``,
off with ``NANOFB_NO_CACHE=1``) so that a new process reads them instead of
deriving them again. The exact worst case over the uncertainty box
(:func:`robust_hurwitz_min`, :func:`travel_worst_case`) lives here too, below
``check`` and ``analysis``, which both use it.
"""

from ._cache import cache_dir as cache_dir
from ._cache import cache_stats as cache_stats
from ._cache import canonical_form as canonical_form
from ._cache import clear_cache as clear_cache
from ._cache import disk_cached as disk_cached
from ._cache import source_fingerprint as source_fingerprint
from ._calibration import CalibrationLimits as CalibrationLimits
from ._calibration import calibration_exprs as calibration_exprs
from ._calibration import calibration_limits as calibration_limits
from ._calibration import lattice_residual_exprs as lattice_residual_exprs
from ._conditions import TRAVEL as TRAVEL
from ._conditions import condition_sides as condition_sides
from ._conditions import robust_condition_exprs as robust_condition_exprs
from ._conditions import solve_linear as solve_linear
from ._covariance import COVARIANCE_MODELS as COVARIANCE_MODELS
from ._covariance import LyapunovCovariance as LyapunovCovariance
from ._covariance import lyapunov_covariance as lyapunov_covariance
from ._error_system import ErrorSystem as ErrorSystem
from ._error_system import closed_loop_drift as closed_loop_drift
from ._error_system import error_system as error_system
from ._error_system import lattice_phases as lattice_phases
from ._estimator import estimator_lattice_error as estimator_lattice_error
from ._estimator import estimator_loop_slope as estimator_loop_slope
from ._estimator import estimator_noise as estimator_noise
from ._estimator import estimator_static_bias as estimator_static_bias
from ._estimator import exprel as exprel
from ._estimator import filter_dc_gain as filter_dc_gain
from ._estimator import window_filter_response as window_filter_response
from ._estimator import zoh_lattice_force_error as zoh_lattice_force_error
from ._numeric import NumericFunction as NumericFunction
from ._numeric import numeric_function as numeric_function
from ._paper_bounds import first_order_delta_x as first_order_delta_x
from ._paper_bounds import first_order_stiffness as first_order_stiffness
from ._paper_bounds import max_abs_over_phase as max_abs_over_phase
from ._paper_bounds import paper_bounds as paper_bounds
from ._routh import RouthArray as RouthArray
from ._routh import RouthEvent as RouthEvent
from ._routh import hurwitz_conditions as hurwitz_conditions
from ._routh import routh_array as routh_array
from ._symbols import GAIN_KEYS as GAIN_KEYS
from ._symbols import SYMBOLS as SYMBOLS
from ._symbols import UNCERTAINTY_KEYS as UNCERTAINTY_KEYS
from ._travel_worst_case import WorstCase as WorstCase
from ._travel_worst_case import drift_range as drift_range
from ._travel_worst_case import travel_worst_case as travel_worst_case
from ._worst_case import PHASE_MODELS as PHASE_MODELS
from ._worst_case import RobustBounds as RobustBounds
from ._worst_case import StructureError as StructureError
from ._worst_case import box_half_widths as box_half_widths
from ._worst_case import box_validity_limit as box_validity_limit
from ._worst_case import hurwitz_box_keys as hurwitz_box_keys
from ._worst_case import resolve_phase as resolve_phase
from ._worst_case import robust_bounds as robust_bounds
from ._worst_case import robust_hurwitz_min as robust_hurwitz_min
from ._worst_case import stiffness_min as stiffness_min
