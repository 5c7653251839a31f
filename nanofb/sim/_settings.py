"""Run settings: every choice of one simulation, resolved once from the design and the caller's arguments.

:class:`SimSettings` is to :func:`~nanofb.sim.simulate` what diffrax's ``SaveAt`` and
``PIDController`` are to ``diffeqsolve``: the choices travel as one frozen object, so the cost
pre-flight (:func:`~nanofb.sim.simulation_cost`, :meth:`SimSettings.cost`), the validation runner,
the sweep's plan and the run itself read the same sample period, base step, friction law, model,
scheme and step control, and cannot disagree. :meth:`SimSettings.resolve` applies the defaults
("the argument, else the design's") in one place; ``__post_init__`` checks that the resolved values
fit together (``Ts/dt``, ``t_end/Ts``, ``save_every/Ts`` integers, ``brownian_dt = dt 2^b``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numba
import numpy as np

from .._config import threads
from .._params import Design, DesignError, as_internal, integer_ratio
from ._friction import FRICTION_LAWS
from ._integrators import MODELS, SCHEMES, StepControl
from ._kcontrol import CompiledController
from ._kstatespace import as_compiled_statespace
from ._preflight import WINDOW_CONTROLLERS, RunCost, default_stride, run_cost
from ._registry import CONTROLLERS, ControllerEntry, design_controller
from ._step_choice import StepChoice, choose_step

__all__ = ["SimSettings", "CONTROLLER_IMPLS", "KEYWORDS", "resolve_controller"]

CONTROLLER_IMPLS = ("auto", "compiled", "python")
#: The keyword arguments of :meth:`SimSettings.resolve` (and so of ``simulate``) besides ``design``.
KEYWORDS = ("controller", "t_end", "n_paths", "seed", "dt", "model", "friction", "save_every", "Ts",
            "progress", "scheme", "step", "brownian_dt", "first_path", "scheduler", "chunk_paths",
            "controller_impl", "force")


def _pick(registry: dict, name: Any, key: str) -> Any:
    if not isinstance(name, str) or name not in registry:
        raise DesignError(key, f"unknown {key} {name!r}; known: {', '.join(registry)}")
    return registry[name]


def _multiple(value: float, unit: float, key: str, what: str) -> int:
    k = integer_ratio(value, unit)
    if k is None:
        raise DesignError(key, f"{what} = {value:g} s must be a positive multiple of {unit:g} s")
    return k


def _count(value: Any, key: str, low: int, high: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not low <= value < high:
        raise DesignError(key, f"must be {what}, got {value!r}")
    return int(value)


def _seconds(value: Any, key: str) -> float | None:
    value = as_internal(value, "s", key)  # a pint Quantity of time -> s
    if value is None:
        return None
    if (isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
            or value <= 0):
        raise DesignError(key, f"must be a positive number of seconds, got {value!r}")
    return float(value)


def resolve_controller(controller: Any, impl: str = "auto"
                       ) -> tuple[ControllerEntry, CompiledController | None]:
    """``(entry, compiled or None)`` for a ``controller`` argument and ``controller_impl``.

    ``compiled`` is ``None`` when the run takes the Python implementation (the slow path).
    """
    if impl not in CONTROLLER_IMPLS:
        raise DesignError("controller_impl",
                          f"unknown controller_impl {impl!r}; known: {', '.join(CONTROLLER_IMPLS)}")
    controller = as_compiled_statespace(controller)  # a discrete control.StateSpace runs compiled
    if isinstance(controller, str):
        entry = _pick(CONTROLLERS, controller, "controller")
    elif isinstance(controller, ControllerEntry):
        entry = controller
    elif isinstance(controller, CompiledController):
        entry = ControllerEntry(controller.name, compiled=controller)
    elif callable(controller):  # a Python factory (or PythonController class) instead of a registry name
        entry = ControllerEntry(getattr(controller, "__name__", type(controller).__name__), python=controller)
    else:
        raise TypeError("controller must be a name, a ControllerEntry, a CompiledController or a factory, "
                        f"got {type(controller).__name__}")
    if impl == "python" or (impl == "auto" and entry.compiled is None):
        if entry.python is None:
            raise DesignError("controller_impl", f"controller {entry.name!r} has no Python implementation")
        return entry, None
    if entry.compiled is None:
        raise DesignError("controller_impl", f"controller {entry.name!r} has no compiled implementation")
    return entry, entry.compiled


@dataclass(frozen=True, kw_only=True)
class SimSettings:
    """The resolved settings of one ensemble run (build with :meth:`resolve`).

    Attributes
    ----------
    controller : ControllerEntry
        The controller, options bound (its ``name`` is what the run records).
    compiled : CompiledController or None
        The implementation the run takes; ``None``: the Python one (the slow path).
    Ts, dt, t_end : float
        Sample period, base step and duration [s].
    n_paths, seed, first_path : int
        Paths, seed, index of the first path in the seed's path streams.
    model, friction, scheme : str
        Keys of :data:`MODELS`, :data:`FRICTION_LAWS`, :data:`SCHEMES`.
    step : StepControl
        Refinement tolerances and limits.
    brownian_dt : float
        Root step of the Brownian tree, ``dt 2^b``.
    save_every : float or None
        Output interval [s] as asked (``None``: :func:`default_stride`).
    choice : StepChoice
        Why ``dt`` is what it is (regime, time scales).
    progress : bool or None
        Progress bars (``None``: the configured default, :func:`nanofb._config.progress_enabled`).
    force : bool
        Run past the cost limits.
    scheduler : str, distributed.Client or None
        Dask scheduler of the paths (``None``: in process).
    chunk_paths : int or None
        Paths per Dask task.
    keywords : tuple of (str, object)
        The caller's arguments these settings were resolved from (each Dask chunk resolves them again).
    n_sub, n_samples, stride, n_save, brownian_level : int
        Derived: base steps per sample, samples, samples per output, outputs, ``b`` of ``brownian_dt``.

    Raises
    ------
    DesignError
        Naming the setting that does not fit (``dt``, ``t_end``, ``save_every``, ``brownian_dt``, ...).
    """

    controller: ControllerEntry
    compiled: CompiledController | None
    Ts: float
    dt: float
    t_end: float
    n_paths: int
    seed: int = 0
    first_path: int = 0
    model: str = "inertial"
    friction: str = "smooth"
    scheme: str = "exponential"
    step: StepControl = field(default_factory=StepControl)
    brownian_dt: float | None = None
    save_every: float | None = None
    choice: StepChoice
    progress: bool | None = True
    force: bool = False
    scheduler: Any = None
    chunk_paths: int | None = None
    keywords: tuple[tuple[str, Any], ...] = ()
    n_sub: int = field(init=False)
    n_samples: int = field(init=False)
    #: The keyword arguments of :meth:`resolve` (and of ``simulate``).
    KEYWORDS: ClassVar[tuple[str, ...]] = KEYWORDS
    stride: int = field(init=False)
    n_save: int = field(init=False)
    brownian_level: int = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.controller, ControllerEntry):
            raise TypeError("SimSettings.controller must be a ControllerEntry")
        if self.compiled is not None and self.compiled is not self.controller.compiled:
            raise TypeError("SimSettings.compiled must be the controller's compiled implementation or None")
        if self.compiled is None and self.controller.python is None:
            raise DesignError("controller_impl", f"controller {self.controller.name!r} has no Python "
                              "implementation")
        _pick(FRICTION_LAWS, self.friction, "friction")
        sch = _pick(SCHEMES, self.scheme, "scheme")
        _pick(MODELS, self.model, "model")
        if self.model not in sch.models:
            raise DesignError("scheme", f"scheme {self.scheme!r} does not support the {self.model} model")
        _count(self.n_paths, "n_paths", 1, 2**62, "a positive integer")
        _count(self.seed, "seed", 0, 2**63, "an integer in [0, 2**63)")
        _count(self.first_path, "first_path", 0, 2**62, "a non-negative integer")
        for key in ("Ts", "dt", "t_end", "brownian_dt", "save_every"):
            value = getattr(self, key)
            if value is not None and not (isinstance(value, float) and math.isfinite(value) and value > 0):
                raise DesignError(key, f"must be a positive number of seconds, got {value!r}")
        if not isinstance(self.step, StepControl):
            raise TypeError("step must be a StepControl")
        if not isinstance(self.choice, StepChoice) or self.choice.dt != self.dt:
            raise TypeError("SimSettings.choice must be the StepChoice of dt")
        if self.chunk_paths is not None and self.scheduler is None:
            raise DesignError("chunk_paths", "needs a scheduler (chunks are Dask tasks)")
        put = object.__setattr__
        put(self, "n_sub", _multiple(self.Ts, self.dt, "dt", "Ts"))
        put(self, "n_samples", _multiple(self.t_end, self.Ts, "t_end", "t_end"))
        ratio = (self.brownian_dt if self.brownian_dt is not None else self.dt) / self.dt
        base = int(round(math.log2(ratio))) if ratio >= 1 else -1
        if base < 0 or abs(ratio - 2.0**base) > 1e-9 * ratio:
            raise DesignError("brownian_dt", f"must be dt * 2**b for an integer b >= 0 (dt = {self.dt:g} s)")
        if base + self.step.max_level > 60:
            raise DesignError("step.max_level", "brownian_dt/dt and max_level together exceed 60 levels")
        put(self, "brownian_level", base)
        put(self, "stride", default_stride(self.n_samples) if self.save_every is None
            else _multiple(self.save_every, self.Ts, "save_every", "save_every"))
        put(self, "n_save", self.n_samples // self.stride + 1)

    @classmethod
    def resolve(
        cls,
        design: Design,
        *,
        controller: Any = None,
        t_end: Any = 20.0,
        n_paths: int = 20,
        seed: int = 0,
        dt: Any = None,
        model: str = "inertial",
        friction: str | None = None,
        save_every: Any = None,
        Ts: Any = None,
        progress: bool | None = True,
        scheme: str = "exponential",
        step: StepControl | None = None,
        brownian_dt: Any = None,
        first_path: int = 0,
        scheduler: Any = None,
        chunk_paths: int | None = None,
        controller_impl: str = "auto",
        force: bool = False,
    ) -> SimSettings:
        """The settings of ``simulate(design, **keywords)``: defaults applied once, here.

        The keywords are those of :func:`~nanofb.sim.simulate` (see there); ``controller=None``
        is the design's own choice (:func:`design_controller`), ``Ts=None`` the design's sample
        period, ``dt=None`` the step of :func:`~nanofb.sim._step_choice.choose_step` for this
        friction law, model, scheme and step control.
        """
        if not isinstance(design, Design):
            raise TypeError(f"design must be a Design, got {type(design).__name__}")
        keywords = {k: v for k, v in locals().items() if k in KEYWORDS}
        if controller is None:
            controller = design_controller(**design.controller.choice())
        entry, compiled = resolve_controller(controller, controller_impl)
        if friction is None:  # the design's [plant] friction
            friction = design.plant.friction
        _pick(FRICTION_LAWS, friction, "friction")
        sch = _pick(SCHEMES, scheme, "scheme")
        _pick(MODELS, model, "model")
        if model not in sch.models:
            raise DesignError("scheme", f"scheme {scheme!r} does not support the {model} model")
        n_paths = _count(n_paths, "n_paths", 1, 2**62, "a positive integer")
        seed = _count(seed, "seed", 0, 2**63, "an integer in [0, 2**63)")
        t_end_s, dt_s, Ts_s, save_s, bdt_s = (_seconds(v, k) for k, v in (
            ("t_end", t_end), ("dt", dt), ("Ts", Ts), ("save_every", save_every),
            ("brownian_dt", brownian_dt)))
        if t_end_s is None:
            raise DesignError("t_end", "must be a positive number of seconds, got None")
        first_path = _count(first_path, "first_path", 0, 2**62, "a non-negative integer")
        step = step or StepControl()
        if not isinstance(step, StepControl):
            raise TypeError("step must be a StepControl")
        Ts_s = Ts_s if Ts_s is not None else design.controller.sample_period
        choice = choose_step(design, Ts_s, t_end=t_end_s, n_paths=n_paths, friction=friction, model=model,
                             scheme=scheme, step=step, dt=dt_s, feedback=_feedback(entry, compiled),
                             threads=None)
        return cls(controller=entry, compiled=compiled, Ts=Ts_s, dt=choice.dt, t_end=t_end_s, n_paths=n_paths,
                   seed=seed, first_path=first_path, model=model, friction=friction, scheme=scheme, step=step,
                   brownian_dt=bdt_s, save_every=save_s, choice=choice, progress=progress,
                   force=bool(force), scheduler=scheduler, chunk_paths=chunk_paths,
                   keywords=tuple(keywords.items()))

    @property
    def name(self) -> str:
        """The controller's name (with its options), as the run records it."""
        return self.controller.name

    @property
    def feedback(self) -> bool:
        """Whether the controller samples (the open loop is a ramp)."""
        return _feedback(self.controller, self.compiled)

    @property
    def impl(self) -> str:
        """``compiled`` or ``python``: the implementation the run takes."""
        return "compiled" if self.compiled is not None else "python"

    def label(self, design: Design) -> str:
        """``simulate NAME (controller)``: the run in messages."""
        return f"simulate {design.name} ({self.name})"

    def with_keywords(self, design: Design, **keywords: Any) -> SimSettings:
        """Settings resolved from the same caller's arguments with ``keywords`` changed."""
        return SimSettings.resolve(design, **{**dict(self.keywords), **keywords})

    def cost(self, design: Design, *, refinement: float = 1.0) -> RunCost:
        """Estimated cost of the run (:func:`~nanofb.sim._preflight.run_cost`), from these settings.

        ``refinement``: sub-steps per base step, when a pilot measured it
        (:func:`~nanofb.sim.simulation_cost` does); 1 otherwise (a lower bound).
        """
        window = design.controller.T / self.Ts if self.name.split("(", 1)[0] in WINDOW_CONTROLLERS else 0.0
        n = threads()
        travel = abs(design.initial.x0) + design.motion.v_star * self.t_end
        return run_cost(label=self.label(design), n_paths=self.n_paths, t_end=self.t_end, Ts=self.Ts,
                        dt=self.dt,
                        stride=self.stride, window_samples=window, feedback=self.feedback,
                        compiled=self.compiled is not None,
                        threads=n if n is not None else numba.config.NUMBA_NUM_THREADS,
                        lattice_periods=travel / design.true_plant().a, choice=self.choice,
                        refinement=refinement)


def _feedback(entry: ControllerEntry, compiled: CompiledController | None) -> bool:
    """Whether the controller samples (for the step choice): the open loop is a ramp, not sampled."""
    if compiled is not None:
        return compiled.step is not None
    return entry.name.split("(", 1)[0] != "open-loop"

