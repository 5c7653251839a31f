"""Gain tuning in Jupyter: the plain callback functions behind the widgets, and the ``GainTuner`` app.

Every widget callback is a function here, usable and tested without a
browser: :func:`tuning_state` builds the design from widget values,
:func:`check_table_html` renders ``nanofb check`` with pass/fail colouring,
:func:`pole_map` and :func:`region_panel` are the analysis panels (the region
is cached, so moving the design point only moves the marker),
:func:`short_sim` and :func:`noisy_ensemble` run the simulator, and
:func:`save_design` writes a design file that ``nanofb check`` accepts.
"""

from ._app import ANALYSIS_PARTS as ANALYSIS_PARTS
from ._app import GainTuner as GainTuner
from ._app import guarded_callback as guarded_callback
from ._design_panel import DesignPanel as DesignPanel
from ._figure import render_png as render_png
from ._figure import tuning_figure as tuning_figure
from ._html import FAIL_COLOR as FAIL_COLOR
from ._html import PASS_COLOR as PASS_COLOR
from ._html import check_table_html as check_table_html
from ._html import error_html as error_html
from ._poles import PoleMap as PoleMap
from ._poles import pole_map as pole_map
from ._region_panel import RegionCache as RegionCache
from ._region_panel import RegionGrid as RegionGrid
from ._region_panel import RegionPanel as RegionPanel
from ._region_panel import region_panel as region_panel
from ._save import SavedDesign as SavedDesign
from ._save import save_design as save_design
from ._sim import ShortSim as ShortSim
from ._sim import deterministic as deterministic
from ._sim import noisy_ensemble as noisy_ensemble
from ._sim import short_sim as short_sim
from ._state import KEEP as KEEP
from ._state import SLIDERS as SLIDERS
from ._state import SliderSpec as SliderSpec
from ._state import slider_bounds as slider_bounds
from ._state import tuning_state as tuning_state
from ._state import uncertainty_values as uncertainty_values
from ._view import PoleView as PoleView
from ._view import RegionView as RegionView
