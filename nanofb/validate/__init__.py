"""Validation by simulation: a design's nonlinear ensembles against its linear predictions.

``validate_design`` (what ``nanofb validate`` runs), the corners of an
uncertainty box, the stick-slip criterion, the linear predictions, and the run
cache (:class:`Runner`) that ``nanofb reproduce`` shares, and the mechanism of the paper
estimator's mean error (:func:`paper_estimator_bias`, docs/paper-estimator.md). Above ``sim``,
``check`` and ``analysis``; below ``report``, ``tuning`` and ``cli``.
"""

from ._metrics import STICK_SLIP_THRESHOLD as STICK_SLIP_THRESHOLD
from ._metrics import PathSlips as PathSlips
from ._metrics import StickSlip as StickSlip
from ._metrics import linear_prediction as linear_prediction
from ._metrics import path_slips as path_slips
from ._metrics import path_slips_of as path_slips_of
from ._metrics import stick_slip as stick_slip
from ._paper_loop import PaperLoopMeasurement as PaperLoopMeasurement
from ._paper_loop import PaperLoopPrediction as PaperLoopPrediction
from ._paper_loop import measure_paper_loop as measure_paper_loop
from ._paper_loop import paper_estimator_bias as paper_estimator_bias
from ._runs import Runner as Runner
from ._runs import RunSettings as RunSettings
from ._runs import output_interval as output_interval
from ._spec import Z95 as Z95
from ._spec import SpecPrediction as SpecPrediction
from ._spec import default_t_end as default_t_end
from ._spec import spec_prediction as spec_prediction
from ._spec import upper_bound as upper_bound
from ._validate import ValidationResult as ValidationResult
from ._validate import box_corners as box_corners
from ._validate import box_samples as box_samples
from ._validate import calibration_offset as calibration_offset
from ._validate import validate_design as validate_design
from ._validate import worst_calibration_offset as worst_calibration_offset
