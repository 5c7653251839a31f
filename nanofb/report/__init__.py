"""``nanofb reproduce`` and ``nanofb validate``: the paper checked end to end, and any design validated."""

from ._claims import PAPER_CLAIMS as PAPER_CLAIMS
from ._claims import Claim as Claim
from ._metrics import STICK_SLIP_THRESHOLD as STICK_SLIP_THRESHOLD
from ._metrics import StickSlip as StickSlip
from ._metrics import linear_prediction as linear_prediction
from ._metrics import stick_slip as stick_slip
from ._reproduce import ESTIMATORS as ESTIMATORS
from ._reproduce import Reproduction as Reproduction
from ._reproduce import Row as Row
from ._reproduce import printed_match as printed_match
from ._reproduce import reproduce as reproduce
from ._runs import RunSettings as RunSettings
from ._validate import ValidationResult as ValidationResult
from ._validate import validate_design as validate_design
