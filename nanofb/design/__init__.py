"""Design search above ``validate`` and ``sweep``: the spec's limits and ``nanofb design --validate``.

* :func:`spec_limits` (analysis only): for the best causal design of the search box, which spec
  items the sampled/continuous linear analysis predicts to fail, and which plant property
  (``D_xi``, ``D_eta``, the uncertainty box) or hardware limit (``Ts_min``, a gain bound) limits
  each, with the value needed (:class:`LimitReport`).
* :func:`tradeoff` (analysis only): the best predicted ``sigma_x`` and stick-slip index per estimator
  and feed-forward choice against one limiting quantity (:class:`Tradeoff`, with ``.plot()``).
* :func:`design_validate`: the screen, then nonlinear simulations of the best candidates with
  several seeds until one meets the spec with the stated confidence (:class:`DesignSearch`).

See docs/design.md.
"""

from ._limits import Limit as Limit
from ._limits import LimitReport as LimitReport
from ._limits import spec_limits as spec_limits
from ._screen import SCREEN_ESTIMATORS as SCREEN_ESTIMATORS
from ._screen import Candidate as Candidate
from ._screen import Prediction as Prediction
from ._screen import SearchBox as SearchBox
from ._search import DesignSearch as DesignSearch
from ._search import design_validate as design_validate
from ._tradeoff import tradeoff as tradeoff
from ._tradeoff_result import QUANTITIES as QUANTITIES
from ._tradeoff_result import Tradeoff as Tradeoff
from ._tradeoff_result import TradeoffPoint as TradeoffPoint
from ._tradeoff_result import ValidatedPoint as ValidatedPoint

__all__ = ["Candidate", "DesignSearch", "design_validate", "Limit", "LimitReport", "Prediction", "QUANTITIES",
           "SCREEN_ESTIMATORS", "SearchBox", "spec_limits", "Tradeoff", "TradeoffPoint", "ValidatedPoint",
           "tradeoff"]
