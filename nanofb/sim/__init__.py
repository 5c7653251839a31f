"""Nonlinear SDE ensemble simulator of the AFM tip with the sampled-data feedback loop.

See ``docs/simulator.md`` for the scheme, its orders and limits.
"""

from ._controllers import AnalysisEstimator as AnalysisEstimator
from ._controllers import Estimator as Estimator
from ._controllers import IdealEstimator as IdealEstimator
from ._controllers import Law as Law
from ._controllers import Measurement as Measurement
from ._controllers import OpenLoop as OpenLoop
from ._controllers import PaperEstimator as PaperEstimator
from ._controllers import PaperLaw as PaperLaw
from ._controllers import PythonController as PythonController
from ._controllers import SampledController as SampledController
from ._controllers import loop_root_count as loop_root_count
from ._ensemble import simulate as simulate
from ._ensemble import simulation_cost as simulation_cost
from ._estimators_py import DirectEstimator as DirectEstimator
from ._estimators_py import KalmanEstimator as KalmanEstimator
from ._friction import FRICTION_LAWS as FRICTION_LAWS
from ._friction import FrictionLaw as FrictionLaw
from ._friction import friction_force as friction_force
from ._friction import smooth_tolerance as smooth_tolerance
from ._integrators import MODELS as MODELS
from ._integrators import SCHEMES as SCHEMES
from ._integrators import Scheme as Scheme
from ._integrators import StepControl as StepControl
from ._jit import caching_disabled as caching_disabled
from ._kcontrol import INIT_SIG as INIT_SIG
from ._kcontrol import LP_A as LP_A
from ._kcontrol import LP_F2 as LP_F2
from ._kcontrol import LP_FMEAN as LP_FMEAN
from ._kcontrol import LP_K as LP_K
from ._kcontrol import LP_KC as LP_KC
from ._kcontrol import LP_KI as LP_KI
from ._kcontrol import LP_KX as LP_KX
from ._kcontrol import LP_TS as LP_TS
from ._kcontrol import LP_VS as LP_VS
from ._kcontrol import N_LAW_P as N_LAW_P
from ._kcontrol import N_LAW_S as N_LAW_S
from ._kcontrol import STEP_SIG as STEP_SIG
from ._kcontrol import CompiledController as CompiledController
from ._kcontrol import law_control as law_control
from ._kcontrol import law_params as law_params
from ._kcontrol import law_rhs as law_rhs
from ._kcontrol import law_start as law_start
from ._kstatespace import statespace_controller as statespace_controller
from ._loop import nearest_roots as nearest_roots
from ._loop import root_constants as root_constants
from ._preflight import RunCost as RunCost
from ._preflight import check_cost as check_cost
from ._registry import CONTROLLERS as CONTROLLERS
from ._registry import ControllerEntry as ControllerEntry
from ._registry import controller_factory as controller_factory
from ._registry import design_controller as design_controller
from ._registry import register_controller as register_controller
from ._result import MIN_STATIONARY_PATHS as MIN_STATIONARY_PATHS
from ._result import NETCDF_ENGINE as NETCDF_ENGINE
from ._result import REASONS as REASONS
from ._result import SimPlot as SimPlot
from ._result import SimResult as SimResult
from ._settings import SimSettings as SimSettings
from ._step_choice import default_dt as default_dt

__all__ = [
    # the law's parameter layout (nanofb.export reads it)
    "LP_A", "LP_F2", "LP_FMEAN", "LP_K", "LP_KC", "LP_KI", "LP_KX", "LP_TS", "LP_VS", "root_constants",
    "simulate",
    "simulation_cost",
    "SimSettings",
    "check_cost",
    "RunCost",
    "caching_disabled",
    "SimResult",
    "SimPlot",
    "CONTROLLERS",
    "FRICTION_LAWS",
    "MODELS",
    "SCHEMES",
    "REASONS",
    "MIN_STATIONARY_PATHS",
    "StepControl",
    "Scheme",
    "FrictionLaw",
    "PythonController",
    "ControllerEntry",
    "controller_factory",
    "design_controller",
    "CompiledController",
    "statespace_controller",
    "STEP_SIG",
    "INIT_SIG",
    "law_params",
    "law_start",
    "law_control",
    "law_rhs",
    "N_LAW_P",
    "N_LAW_S",
    "Estimator",
    "Law",
    "Measurement",
    "SampledController",
    "OpenLoop",
    "PaperEstimator",
    "AnalysisEstimator",
    "IdealEstimator",
    "PaperLaw",
    "DirectEstimator",
    "KalmanEstimator",
    "register_controller",
    "loop_root_count",
    "nearest_roots",
    "default_dt",
    "NETCDF_ENGINE",
    "friction_force",
    "smooth_tolerance",
]

