"""The estimator realizations the report runs side by side (its sections share them)."""

from ..estimators import ESTIMATOR_ENTRIES

__all__ = ["ESTIMATORS"]

#: The estimator realizations the report runs side by side (controller keys of :mod:`nanofb.sim`):
#: on the paper's designs, and in the weak-noise regime where the linear theory is meant to hold
#: (the entries of :data:`nanofb.estimators.ESTIMATOR_ENTRIES` marked ``in_report``: a view).
ESTIMATORS = tuple(name for name, e in ESTIMATOR_ENTRIES.items() if e.in_report)
