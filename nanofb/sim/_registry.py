"""The controller registry: a compiled implementation (fast path), a Python one (slow path), or both.

Every controller, built in or registered, is one :class:`ControllerEntry` of :data:`CONTROLLERS`.
Options (``feedforward=False`` for the paper law, ``tau`` for ``direct``, the
:class:`~nanofb.estimators.Kalman` keywords for ``kalman``) are bound to an entry with
:func:`controller_factory` (or :meth:`ControllerEntry.with_options`); both implementations receive
them as keywords, ``setup(design, *, Ts, **options)`` and ``factory(design, *, Ts, n_paths,
**options)``. :func:`design_controller` maps a design's controller choice (the design-file keys
``controller.estimator``, ``controller.feedforward``, ``controller.lowpass_tau``, ...) to an entry.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .._params import Design, DesignError
from ..estimators import ESTIMATOR_ENTRIES, implementations
from . import _estimators_py
from ._controllers import (
    LAW_OPTIONS,
    PYTHON_CONTROLLERS,
    ControllerFactory,
    Estimator,
    Law,
    PaperLaw,
    PythonController,
    paired,
)
from ._kbuiltins import BUILTIN_COMPILED
from ._kcontrol import CompiledController
from ._kestimators import ESTIMATOR_COMPILED

__all__ = ["ControllerEntry", "CONTROLLERS", "BUILTIN_CONTROLLERS", "register_controller",
           "controller_factory", "design_controller", "ESTIMATOR_CONTROLLERS"]


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller, with the options bound to it.

    ``compiled`` runs inside the kernel and is what :func:`~nanofb.sim.simulate` uses by
    default; ``python`` is a ``factory(design, *, Ts, n_paths, **options) -> PythonController``
    run once per sample from Python (the slow path; the built-ins keep theirs as reference
    implementations, ``simulate(..., controller_impl="python")``). ``options`` (pairs, in the
    order given) go to either implementation as keywords.
    """

    name: str
    compiled: CompiledController | None = None
    python: ControllerFactory | None = None
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self):
        if self.compiled is None and self.python is None:
            raise TypeError(f"controller {self.name!r} needs a compiled or a Python implementation")
        if self.compiled is not None and not isinstance(self.compiled, CompiledController):
            raise TypeError(f"controller {self.name!r}: compiled must be a CompiledController, "
                            f"got {type(self.compiled).__name__}")
        if self.python is not None and not callable(self.python):
            raise TypeError(f"controller factory for {self.name!r} is not callable")
        if not all(isinstance(kv, tuple) and len(kv) == 2 and isinstance(kv[0], str) for kv in self.options):
            raise TypeError(f"controller {self.name!r}: options must be (name, value) pairs")

    @property
    def kwargs(self) -> dict[str, Any]:
        """The bound options as keywords."""
        return dict(self.options)

    def with_options(self, **options: Any) -> ControllerEntry:
        """This controller with ``options`` bound (added to, or replacing, those already bound).

        The name records them, e.g. ``direct(tau=0.01, feedforward=off)``. Unknown options raise
        ``TypeError`` when :func:`~nanofb.sim.simulate` sets the controller up.
        """
        ff = options.get("feedforward", True)
        if not isinstance(ff, bool):
            raise DesignError("controller.feedforward", f"must be true or false, got {ff!r}")
        merged = {**self.kwargs, **options}
        base = self.name.split("(", 1)[0]
        name = f"{base}({', '.join(_fmt(k, v) for k, v in merged.items())})" if merged else base
        return dataclasses.replace(self, name=name, options=tuple(merged.items()))

    def python_controller(self, design: Design, *, Ts: float, n_paths: int) -> PythonController:
        """The Python implementation, set up for a run (the slow path)."""
        if self.python is None:
            raise DesignError("controller_impl", f"controller {self.name!r} has no Python implementation")
        return self.python(design, Ts=Ts, n_paths=n_paths, **self.kwargs)

    def compiled_setup(self, design: Design, *, Ts: float):
        """``(params, n_state)`` of the compiled implementation for a run."""
        if self.compiled is None:
            raise DesignError("controller_impl", f"controller {self.name!r} has no compiled implementation")
        return self.compiled.make(design, Ts=Ts, **self.kwargs)


def _fmt(k: str, v: Any) -> str:
    if k in LAW_OPTIONS and isinstance(v, bool):
        return f"{k}={'on' if v else 'off'}"
    return f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"


#: Estimator controllers of :mod:`nanofb.estimators` paired with the paper's law (Python references):
#: the entries of :data:`nanofb.estimators.ESTIMATOR_ENTRIES` whose reference is in
#: :mod:`nanofb.sim._estimators_py` (a view).
ESTIMATOR_CONTROLLERS: dict[str, ControllerFactory] = {
    name: paired(cls, PaperLaw, **options)
    for name, (cls, options) in implementations("python", _estimators_py.__name__).items()
}

#: Controllers by name (the ``controller`` parameter of :func:`~nanofb.sim.simulate`).
CONTROLLERS: dict[str, ControllerEntry] = {
    name: ControllerEntry(name, compiled={**BUILTIN_COMPILED, **ESTIMATOR_COMPILED}[name], python=factory)
    for name, factory in {**PYTHON_CONTROLLERS, **ESTIMATOR_CONTROLLERS}.items()
}
#: Names that :func:`register_controller` refuses to replace.
BUILTIN_CONTROLLERS = frozenset(CONTROLLERS)


def controller_factory(name: str, **options: Any) -> ControllerEntry:
    """A registered controller with fixed options, for ``simulate(controller=...)``.

    The one way to pass controller options: ``feedforward`` (bool) for the law of every
    estimator/law pair; estimator options, e.g. ``tau`` [s] for ``direct``, ``design_phase``,
    ``disturbance``, ``D_xi``, ``D_eta`` for ``kalman``. Both the compiled and the Python
    implementation take them.

    Parameters
    ----------
    name : str
        A key of :data:`CONTROLLERS`.
    **options
        Keyword options of that controller.

    Returns
    -------
    ControllerEntry
        The entry with the options bound, named like ``"direct(tau=0.01, feedforward=off)"``
        (the name ``simulate`` records).

    Examples
    --------
    >>> from nanofb.sim import controller_factory
    >>> controller_factory("paper", feedforward=False).name
    'paper(feedforward=off)'
    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise DesignError("controller", f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name].with_options(**options)


#: ``controller.estimator`` values and the registry keys they select.
_ESTIMATOR_KEYS = {name: name for name in ESTIMATOR_ENTRIES}


def design_controller(estimator: str = "paper", *, feedforward: bool = True, lowpass_tau: float | None = None,
                      kalman_design_phase: float | None = None, kalman_disturbance: float | None = None
                      ) -> ControllerEntry:
    """The registry entry and options for a design's controller choice (the design-file keys).

    Parameters
    ----------
    estimator : str
        ``controller.estimator``: ``paper`` (default), ``direct``, ``kalman`` (or ``paper-zoh``,
        ``analysis``, ``ideal``).
    feedforward : bool
        ``controller.feedforward``: the law's lattice feed-forward (default on).
    lowpass_tau : float or None
        ``controller.lowpass_tau`` [s]: low-pass time constant of ``direct`` (default none).
    kalman_design_phase : float or None
        ``controller.kalman_design_phase`` [rad] of ``kalman`` (default none: the filter's own, pi).
    kalman_disturbance : float or None
        ``controller.kalman_disturbance`` [nN^2/s] of ``kalman`` (default none).

    Returns
    -------
    ControllerEntry
        The plain registered entry when every option has its default, else one with options.

    Examples
    --------
    >>> from nanofb.sim import design_controller
    >>> design_controller("direct", lowpass_tau=1e-3, feedforward=False).name
    'direct(tau=0.001, feedforward=off)'
    """
    if estimator not in _ESTIMATOR_KEYS:
        raise DesignError("controller.estimator",
                          f"unknown estimator {estimator!r}; known: {', '.join(_ESTIMATOR_KEYS)}")
    if not isinstance(feedforward, bool):
        raise DesignError("controller.feedforward", f"must be true or false, got {feedforward!r}")
    if lowpass_tau is not None and estimator != "direct":
        raise DesignError("controller.lowpass_tau", f"is for the direct estimator only, not {estimator!r}")
    kalman = (("kalman_design_phase", kalman_design_phase), ("kalman_disturbance", kalman_disturbance))
    for key, value in kalman:
        if value is not None and estimator != "kalman":
            raise DesignError(f"controller.{key}", f"is for the kalman estimator only, not {estimator!r}")
    options: dict[str, Any] = {}
    if lowpass_tau is not None:
        options["tau"] = lowpass_tau
    if kalman_design_phase is not None:
        options["design_phase"] = kalman_design_phase
    if kalman_disturbance is not None:
        options["disturbance"] = kalman_disturbance
    if not feedforward:
        options["feedforward"] = False
    entry = CONTROLLERS[_ESTIMATOR_KEYS[estimator]]
    return entry.with_options(**options) if options else entry


def register_controller(name: str, factory: ControllerFactory | None = None, *,
                        estimator: type[Estimator] | None = None, law: type[Law] | None = None,
                        compiled: CompiledController | None = None) -> ControllerEntry:
    """Register a controller under ``name``.

    Pass ``compiled``, a :class:`~nanofb.sim.CompiledController` (runs inside the kernel; its
    functions are compiled here, so a wrong signature fails now), and/or a Python
    implementation (the slow path): a ``factory(design, *, Ts, n_paths) -> PythonController``, or
    an ``estimator`` class and a ``law`` class (subclasses of :class:`Estimator` and :class:`Law`;
    ``law`` defaults to :class:`PaperLaw`). With both, ``simulate`` uses the compiled one
    unless ``controller_impl="python"``.

    Returns
    -------
    ControllerEntry
        The registered entry.
    """
    if not isinstance(name, str) or not name or name != name.strip() or "(" in name:
        raise TypeError(f"controller name must be a non-empty string without outer spaces or '(', "
                        f"got {name!r}")
    if name in BUILTIN_CONTROLLERS:
        raise ValueError(f"controller {name!r} is built in and cannot be replaced; choose another name")
    if factory is not None and (estimator is not None or law is not None):
        raise TypeError("pass either a factory or estimator/law classes, not both")
    if factory is None and estimator is not None:
        factory = paired(estimator, law or PaperLaw)
    elif factory is None and law is not None:
        raise TypeError("register_controller: a law needs an estimator class")
    if factory is None and compiled is None:
        raise TypeError("register_controller needs a compiled controller, a factory or an estimator class")
    if compiled is not None:
        if not isinstance(compiled, CompiledController):
            raise TypeError(f"compiled must be a CompiledController, got {type(compiled).__name__}")
        compiled = dataclasses.replace(compiled, name=name)
        compiled.compile()
    entry = ControllerEntry(name, compiled=compiled, python=factory)
    CONTROLLERS[name] = entry
    return entry
