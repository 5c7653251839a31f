"""``nanofb reproduce``: the paper checked end to end on its presets, written to ``report.md``.

The validation machinery it uses (runs, stick-slip criterion, linear
predictions) is :mod:`nanofb.validate`.
"""

from ._analysis_section import analysis_section as analysis_section
from ._claims import PAPER_CLAIMS as PAPER_CLAIMS
from ._claims import Claim as Claim
from ._claims_section import Row as Row
from ._claims_section import printed_match as printed_match
from ._estimator_section import estimator_section as estimator_section
from ._figures import feedback_figure as feedback_figure
from ._figures import open_loop_figure as open_loop_figure
from ._figures import regime_figure as regime_figure
from ._noise_section import NOISE_PLAN as NOISE_PLAN
from ._noise_section import NoiseSweepPlan as NoiseSweepPlan
from ._noise_section import noise_section as noise_section
from ._regimes import NOISE_REGIMES as NOISE_REGIMES
from ._regimes import RegimeRow as RegimeRow
from ._regimes import decide_regimes as decide_regimes
from ._regimes import regime_design as regime_design
from ._reproduce import ESTIMATORS as ESTIMATORS
from ._reproduce import Reproduction as Reproduction
from ._reproduce import reproduce as reproduce
from ._weak_section import weak_noise_section as weak_noise_section
from ._works_section import works_section as works_section
