"""One entry per estimator: every implementation of it, registered once.

An estimator has up to four faces, in three layers: its causal choice here (coefficients and
discrete linear model, :class:`~nanofb.estimators.EstimatorChoice`), a Python reference and a
compiled version in ``nanofb.sim``, a python-control model in ``nanofb.analysis``, and the label the
report gives it. :class:`EstimatorEntry` holds them all, the higher layers' as import paths
``"module:attribute"`` (this layer is below ``sim`` and ``analysis`` and never imports them): each of
those layers builds its own table from :func:`implementations`, loading only the paths into its own
modules. The tables ``ESTIMATORS`` (here), ``nanofb.sim``'s ``PYTHON_CONTROLLERS``,
``ESTIMATOR_CONTROLLERS``, ``BUILTIN_COMPILED``, ``ESTIMATOR_COMPILED`` and
``nanofb.analysis.ESTIMATOR_SYSTEMS`` are views of :data:`ESTIMATOR_ENTRIES`.

A new estimator: its choice class in this package, its Python and compiled implementations in
``nanofb.sim``, and one :func:`register_estimator` call below.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from ._base import EstimatorChoice
from ._direct import Direct, Ideal
from ._kalman import Kalman
from ._paper import PaperWindow

__all__ = ["EstimatorEntry", "ESTIMATOR_ENTRIES", "LINEAR_MODEL", "register_estimator", "implementations",
           "load_implementation"]

#: ``system`` value of an entry whose python-control model is its choice's discrete ``linear_model``.
LINEAR_MODEL = "linear_model"
_KINDS = ("python", "compiled", "system")


@dataclass(frozen=True)
class EstimatorEntry:
    """Every implementation of one estimator.

    Attributes
    ----------
    name : str
        The key everywhere: ``controller.estimator``, the controller registry, ``estimator=``.
    label : str
        What the report and messages call it.
    choice : type[EstimatorChoice] or None
        Its causal choice (coefficients, discrete linear model); ``None`` for ``analysis``, which
        has no sampled realization of its own.
    choice_options : tuple of (str, object)
        Keywords of ``choice`` that make this estimator (``rule="zoh"`` for ``paper-zoh``).
    python : str
        ``"module:Class"`` of its Python reference, a ``nanofb.sim.Estimator`` paired with the law.
    python_options : tuple of (str, object)
        Keywords of that class.
    compiled : str
        ``"module:NAME"`` of its ``nanofb.sim.CompiledController``.
    system : str or None
        ``"module:builder"`` of its python-control model (``f(design, *, theta, pade_order)``),
        :data:`LINEAR_MODEL` for the choice's discrete ``linear_model``, ``None`` for none.
    realizable : bool
        Whether a design may choose it (the idealizations ``ideal`` and ``analysis`` may not).
    in_report : bool
        Whether the reproduction report runs it side by side with the others.
    """

    name: str
    label: str
    choice: type[EstimatorChoice] | None
    python: str
    compiled: str
    system: str | None = None
    choice_options: tuple[tuple[str, Any], ...] = ()
    python_options: tuple[tuple[str, Any], ...] = ()
    realizable: bool = True
    in_report: bool = False

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip() or "(" in self.name:
            raise ValueError(f"estimator name must be a plain non-empty word, got {self.name!r}")
        if self.choice is not None and not (isinstance(self.choice, type) and issubclass(self.choice,
                                                                                          EstimatorChoice)):
            raise TypeError(f"estimator {self.name!r}: choice must be an EstimatorChoice class")
        for kind in _KINDS:
            path = getattr(self, kind)
            if path is None or (kind == "system" and path == LINEAR_MODEL):
                continue
            if not (isinstance(path, str) and path.count(":") == 1 and all(path.split(":"))):
                raise ValueError(f"estimator {self.name!r}: {kind} must be 'module:attribute', got {path!r}")
        if self.system == LINEAR_MODEL and self.choice is None:
            raise ValueError(f"estimator {self.name!r}: a linear_model system needs a choice")

    def make_choice(self) -> EstimatorChoice:
        """The choice with this entry's options (``PaperWindow(rule="zoh")`` for ``paper-zoh``)."""
        if self.choice is None:
            raise ValueError(f"estimator {self.name!r} has no causal choice")
        return self.choice(**dict(self.choice_options))


#: Every estimator, by name, in registration order.
ESTIMATOR_ENTRIES: dict[str, EstimatorEntry] = {}


def register_estimator(entry: EstimatorEntry) -> EstimatorEntry:
    """Register ``entry`` under its name (once: a second registration of a name is refused)."""
    if not isinstance(entry, EstimatorEntry):
        raise TypeError(f"register_estimator needs an EstimatorEntry, got {type(entry).__name__}")
    if entry.name in ESTIMATOR_ENTRIES:
        raise ValueError(f"estimator {entry.name!r} is already registered")
    ESTIMATOR_ENTRIES[entry.name] = entry
    return entry


def load_implementation(path: str) -> Any:
    """The object at ``"module:attribute"`` (a module being imported returns what it has defined so far)."""
    module, attr = path.split(":")
    return getattr(importlib.import_module(module), attr)


def implementations(kind: str, module: str) -> dict[str, tuple[Any, dict[str, Any]]]:
    """``{name: (object, options)}`` of the entries whose ``kind`` implementation lives in ``module``.

    ``kind`` is ``python``, ``compiled`` or ``system``; a layer builds its table from the entries
    that point into its own modules, so no layer loads another's.
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    out: dict[str, tuple[Any, dict[str, Any]]] = {}
    for name, e in ESTIMATOR_ENTRIES.items():
        path = getattr(e, kind)
        if path is None or path == LINEAR_MODEL or path.split(":")[0] != module:
            continue
        out[name] = (load_implementation(path), dict(e.python_options) if kind == "python" else {})
    return out


_SIM = "nanofb.sim."
_ANALYSIS = "nanofb.analysis._control:"
for _entry in (
    EstimatorEntry("paper", "the paper's window filter, loop solved at each sample", PaperWindow,
                   python=_SIM + "_controllers:PaperEstimator", python_options=(("rule", "solve"),),
                   compiled=_SIM + "_kbuiltins:PAPER", system=_ANALYSIS + "_paper_estimator",
                   in_report=True),
    EstimatorEntry("paper-zoh", "the paper's window filter with the held control (unstable)", PaperWindow,
                   choice_options=(("rule", "zoh"),), python=_SIM + "_controllers:PaperEstimator",
                   python_options=(("rule", "zoh"),), compiled=_SIM + "_kbuiltins:PAPER_ZOH"),
    EstimatorEntry("analysis", "the analysis' exponential decay of xhat - x", None,
                   python=_SIM + "_controllers:AnalysisEstimator", compiled=_SIM + "_kbuiltins:ANALYSIS",
                   system=_ANALYSIS + "_analysis_estimator", realizable=False, in_report=True),
    EstimatorEntry("ideal", "the true position (xhat = x)", Ideal,
                   python=_SIM + "_controllers:IdealEstimator", compiled=_SIM + "_kbuiltins:IDEAL",
                   system=_ANALYSIS + "_ideal_estimator", realizable=False, in_report=True),
    EstimatorEntry("direct", "the force reading's position, optionally low-passed", Direct,
                   python=_SIM + "_estimators_py:DirectEstimator", compiled=_SIM + "_kestimators:DIRECT",
                   system=LINEAR_MODEL),
    EstimatorEntry("kalman", "a steady-state Kalman filter of the sampled tip", Kalman,
                   python=_SIM + "_estimators_py:KalmanEstimator", compiled=_SIM + "_kestimators:KALMAN",
                   system=LINEAR_MODEL),
):
    register_estimator(_entry)
