"""The estimator realizations the report runs side by side (its sections share them)."""

__all__ = ["ESTIMATORS"]

#: The estimator realizations the report runs side by side (controller keys of :mod:`nanofb.sim`):
#: on the paper's designs, and in the weak-noise regime where the linear theory is meant to hold.
ESTIMATORS = ("paper", "analysis", "ideal")
