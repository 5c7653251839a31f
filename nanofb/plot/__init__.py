"""Matplotlib helpers; every function returns a :class:`PlotHandle` (figure, axes, lines)."""

from ._covariance import plot_covariance as plot_covariance
from ._covariance import plot_periodic as plot_periodic
from ._floquet import plot_multipliers as plot_multipliers
from ._gain_design import plot_gain_design as plot_gain_design
from ._handle import PlotHandle as PlotHandle
from ._region_plot import axis_label as axis_label
from ._region_plot import plot_region as plot_region
from ._sampled_loop import plot_sampled_loop as plot_sampled_loop  # noqa: E402
from ._sampled_loop import plot_sampled_region as plot_sampled_region  # noqa: E402
from ._tradeoff import plot_tradeoff as plot_tradeoff  # noqa: E402
