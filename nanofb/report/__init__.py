"""``nanofb reproduce`` and ``nanofb validate``: the paper checked end to end, and any design validated."""

from ._claims import PAPER_CLAIMS as PAPER_CLAIMS
from ._claims import Claim as Claim
from ._figures import feedback_figure as feedback_figure
from ._figures import open_loop_figure as open_loop_figure
from ._metrics import STICK_SLIP_THRESHOLD as STICK_SLIP_THRESHOLD
from ._metrics import StickSlip as StickSlip
from ._metrics import linear_prediction as linear_prediction
from ._metrics import stick_slip as stick_slip
from ._reproduce import ESTIMATORS as ESTIMATORS
from ._reproduce import Reproduction as Reproduction
from ._reproduce import Row as Row
from ._reproduce import printed_match as printed_match
from ._reproduce import reproduce as reproduce
from ._runs import Runner as Runner
from ._runs import RunSettings as RunSettings
from ._sections import analysis_section as analysis_section
from ._sections import weak_noise_section as weak_noise_section
from ._validate import ValidationResult as ValidationResult
from ._validate import validate_design as validate_design
