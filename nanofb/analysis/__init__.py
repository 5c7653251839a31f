"""Numeric analysis: regions, robustness, Floquet, covariance, gain design."""

from ._statespace import ErrorRealization as ErrorRealization
from ._statespace import error_realization as error_realization
from ._robust import MonteCarloRobust as MonteCarloRobust
from ._robust import RobustMargin as RobustMargin
from ._robust import monte_carlo_robust as monte_carlo_robust
from ._robust import robust_hurwitz_min as robust_hurwitz_min
from ._robust import robust_margin as robust_margin
from ._robust import uncertainty_scale_margin as uncertainty_scale_margin
