"""``simulate``: ensembles of the nonlinear SDE with a sampled-data controller."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from .._config import open_progress_bar, progress_enabled, threads
from .._design_file import design_to_toml
from .._params import Design, DesignError, as_internal, integer_ratio
from ._closed_loop import DRIVERS, N_OUT, OUT_NAMES, run_compiled
from ._controllers import Measurement, PaperEstimator, PythonController, SampledController, loop_unique
from ._first_run import compile_note
from ._friction import FRICTION_LAWS
from ._integrators import MODELS, SCHEMES, StepControl
from ._kcontrol import CompiledController
from ._kernel import (
    IP_BASE,
    IP_FIRST,
    IP_FRIC,
    IP_LEVELS,
    IP_MODEL,
    IP_NSUB,
    IP_SCHEME,
    IP_SEED,
    N_COUNTS,
    N_IP,
    advance,
    advance_serial,
    workspace,
)
from ._kstatespace import as_compiled_statespace
from ._preflight import WINDOW_CONTROLLERS, RunCost, RunGuard, check_cost, default_stride, run_cost
from ._registry import CONTROLLERS, ControllerEntry, design_controller
from ._result import SimResult, build_dataset
from ._step_choice import choose_step, default_dt
from ._steps import (
    FP_A,
    FP_AVG,
    FP_DPHI,
    FP_DT,
    FP_F0,
    FP_F1,
    FP_F2,
    FP_KC,
    FP_LATNOISE,
    FP_M,
    FP_NOISELIN,
    FP_NSIG,
    FP_SECANT,
    FP_SHIFT,
    FP_SIG,
    FP_SIGETA,
    FP_STIFF,
    FP_TAUV,
    FP_TOLV,
    FP_TOLX,
    FP_V1,
    FP_VFLOOR,
    FP_VMAX,
    FP_VS,
    FP_XMAX,
    N_FP,
    slaved_velocity,
)

__all__ = ["simulate", "default_dt", "simulation_cost"]

#: Base steps per kernel call above which paths are integrated in parallel (Python controllers).
_PARALLEL_MIN_STEPS = 200
#: Progress-bar updates per compiled run (the block size never changes the results).
_BLOCKS = 100
CONTROLLER_IMPLS = ("auto", "compiled", "python")


def _multiple(value: float, unit: float, key: str, what: str) -> int:
    k = integer_ratio(value, unit)
    if k is None:
        raise DesignError(key, f"{what} = {value:g} s must be a positive multiple of {unit:g} s")
    return k


def _pick(registry: dict, name, key: str):
    if name not in registry:
        raise DesignError(key, f"unknown {key} {name!r}; known: {', '.join(registry)}")
    return registry[name]


def _apply_threads() -> None:
    """Use :func:`nanofb._config.threads` threads in the parallel kernel, when set (else numba's default)."""
    n = threads()
    if n is not None:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def simulate(
    design: Design,
    *,
    controller: str | ControllerEntry | CompiledController | Callable[..., PythonController] | None = None,
    t_end: float = 20.0,
    n_paths: int = 20,
    seed: int = 0,
    dt: float | None = None,
    model: str = "inertial",
    friction: str | None = None,
    save_every: float | None = None,
    Ts: float | None = None,
    progress: bool = True,
    scheme: str = "exponential",
    step: StepControl | None = None,
    brownian_dt: float | None = None,
    first_path: int = 0,
    scheduler: Any = None,
    chunk_paths: int | None = None,
    controller_impl: str = "auto",
    force: bool = False,
) -> SimResult:
    """Simulate an ensemble of paths of the plant under a sampled-data controller.

    Parameters
    ----------
    design : Design
        Plant (the true plant ``design.true_plant()`` is integrated), motion,
        controller gains, uncertainty and initial state.
    controller : str, ControllerEntry, CompiledController, callable or None
        ``None`` (default): the design's own choice, ``controller.estimator``,
        ``controller.feedforward``, ... (:func:`design_controller`; ``paper`` unless the design
        file chooses another). A key of :data:`CONTROLLERS` (``open-loop``, ``paper``, ``paper-zoh``,
        ``analysis``, ``ideal``, ``direct``, ``kalman``, or one added by
        :func:`register_controller`), a :class:`ControllerEntry` (one with options bound:
        :func:`controller_factory`, e.g. ``controller_factory("direct", tau=1e-3)``), a
        :class:`CompiledController` (runs inside the kernel), or a Python factory
        ``f(design, *, Ts, n_paths) -> PythonController`` (the slow path: one return to
        Python per sample).
    t_end : float
        Duration [s], a multiple of ``Ts``.
    n_paths : int
        Number of independent paths.
    seed : int
        Non-negative seed; with the same seed, root step and nodes every
        random number is the same whatever the thread count.
    dt : float or None
        Base step [s], ``Ts / n`` for an integer ``n``; default
        :func:`default_dt` (:func:`~nanofb.sim._step_choice.choose_step`:
        ``Ts/10`` unless the noise makes the tip hot).
    model : str
        ``inertial`` or ``overdamped``.
    friction : str or None
        A key of :data:`FRICTION_LAWS` (``smooth``, ``paper``, ``linear``); default the design's
        ``[plant] friction`` (``smooth`` unless the file names another).
    save_every : float or None
        Output interval [s], a multiple of ``Ts``; default about 1000 outputs.
    Ts : float or None
        Controller sample period [s]; default ``T/100``.
    progress : bool
        Show a tqdm bar (also off when the environment turns bars off, :mod:`nanofb._config`).
    scheme : str
        A key of :data:`SCHEMES`.
    step : StepControl or None
        Refinement tolerances and limits (default ``StepControl()``).
    brownian_dt : float or None
        Root step of the Brownian tree, ``dt * 2**b``; default ``dt``. Runs
        with the same ``brownian_dt`` and seed follow the same Brownian path,
        whatever their ``dt`` (used for strong convergence).
    first_path : int
        Index of the first simulated path in the seed's path streams: path ``i``
        of ``simulate(..., n_paths=n, first_path=f)`` is path ``f + i`` of
        ``simulate(..., n_paths=f + n)``, bit for bit. Ensembles are split into
        chunks this way (:mod:`nanofb.sim` with a Dask scheduler).
    scheduler : str, distributed.Client or None
        Run the paths as Dask tasks (``nanofb[dask]``, ``docs/scaling.md``): ``"local"`` or
        ``"local:N"`` (a ``LocalCluster`` of N worker processes, default one per core),
        ``"tcp://HOST:PORT"`` (a running scheduler) or a ``distributed.Client``. The result is
        bit-identical to the run without, except ``wall_time_s``. ``None`` (default): in
        process, Dask not imported.
    chunk_paths : int or None
        Paths per Dask task (default: one chunk per worker thread); needs ``scheduler``.
    controller_impl : str
        ``auto`` (default): the compiled implementation where the controller has one, else
        its Python one; ``compiled`` or ``python`` to insist (the built-ins have both; their
        Python versions are the reference implementations, identical in arithmetic).
    force : bool
        Run even when the cost pre-flight (:func:`simulation_cost`, limits in
        :mod:`nanofb._config`) finds the run absurdly long or large.

    Returns
    -------
    SimResult
        The ensemble, backed by an :class:`xarray.Dataset`.

    Raises
    ------
    CostError
        The estimated (or, while running, the measured) cost exceeds the limits
        and ``force`` is false.
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    if controller is None:
        controller = design_controller(**design.controller.choice())
    if friction is None:
        friction = design.plant.friction
    if scheduler is not None:  # every other parameter of this call goes unchanged to each chunk
        options = {k: v for k, v in locals().items() if k not in ("design", "scheduler", "chunk_paths")}
        from .dask_backend import simulate_distributed  # Dask is optional and heavy: only when asked for

        return simulate_distributed(design, scheduler=scheduler, chunk_paths=chunk_paths, run=simulate,
                                    **options)
    if chunk_paths is not None:
        raise DesignError("chunk_paths", "needs a scheduler (chunks are Dask tasks)")
    entry, cc, controller = _resolve(controller, controller_impl)
    law = _pick(FRICTION_LAWS, friction, "friction")
    sch = _pick(SCHEMES, scheme, "scheme")
    model_code = _pick(MODELS, model, "model")
    if model not in sch.models:
        raise DesignError("scheme", f"scheme {scheme!r} does not support the {model} model")
    if isinstance(n_paths, bool) or not isinstance(n_paths, int | np.integer) or n_paths < 1:
        raise DesignError("n_paths", f"must be a positive integer, got {n_paths!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**63:
        raise DesignError("seed", f"must be an integer in [0, 2**63), got {seed!r}")
    t_end, dt, Ts, save_every, brownian_dt = (  # pint Quantities of time -> s
        as_internal(v, "s", k) for k, v in (("t_end", t_end), ("dt", dt), ("Ts", Ts),
                                            ("save_every", save_every), ("brownian_dt", brownian_dt)))
    for key, val in (("t_end", t_end), ("dt", dt), ("Ts", Ts), ("save_every", save_every),
                     ("brownian_dt", brownian_dt)):
        if val is not None and (isinstance(val, bool) or not isinstance(val, int | float)
                                or not math.isfinite(val) or val <= 0):
            raise DesignError(key, f"must be a positive number of seconds, got {val!r}")
    if isinstance(first_path, bool) or not isinstance(first_path, int | np.integer) or not (
            0 <= first_path < 2**62):
        raise DesignError("first_path", f"must be a non-negative integer, got {first_path!r}")
    step = step or StepControl()
    if not isinstance(step, StepControl):
        raise TypeError("step must be a StepControl")
    n_paths, seed = int(n_paths), int(seed)

    Ts = float(Ts) if Ts is not None else design.controller.sample_period
    choice = choose_step(design, Ts, t_end=float(t_end), n_paths=n_paths, friction=friction, model=model,
                         scheme=scheme, step=step, dt=dt, feedback=_feedback(entry, cc, controller),
                         threads=None)
    dt = choice.dt
    if progress_enabled(progress):
        print(choice.line(), file=sys.stderr)
    n_sub = _multiple(Ts, dt, "dt", "Ts")
    n_samples = _multiple(float(t_end), Ts, "t_end", "t_end")
    bdt = float(brownian_dt) if brownian_dt is not None else dt
    ratio = bdt / dt
    base = int(round(math.log2(ratio))) if ratio >= 1 else -1
    if base < 0 or abs(ratio - 2.0**base) > 1e-9 * ratio:
        raise DesignError("brownian_dt", f"must be dt * 2**b for an integer b >= 0 (dt = {dt:g} s)")
    if base + step.max_level > 60:
        raise DesignError("step.max_level", "brownian_dt/dt and max_level together exceed 60 levels")
    label = f"simulate {design.name} ({controller})"
    cost = _cost(design, label, controller, n_paths, float(t_end), Ts, dt,
                 None if save_every is None else float(save_every), feedback=_feedback(entry, cc, controller))
    check_cost(cost, force=force, progress=progress)
    stride = (_multiple(float(save_every), Ts, "save_every", "save_every") if save_every is not None
              else default_stride(n_samples))
    if n_samples % stride:
        raise DesignError("save_every", f"t_end = {t_end:g} s must be a multiple of save_every")
    n_save = n_samples // stride + 1

    tp = design.true_plant()
    vs = design.motion.v_star
    fp = np.zeros(N_FP)
    fp[FP_KC], fp[FP_M], fp[FP_F0], fp[FP_F1], fp[FP_F2] = tp.k_c, tp.m, tp.F_f0, tp.F_f1, tp.F_f2
    fp[FP_V1], fp[FP_A] = tp.v_1, tp.a
    fp[FP_DPHI] = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    fp[FP_SIG], fp[FP_VS] = math.sqrt(tp.D_xi), vs
    fp[FP_TOLX], fp[FP_TOLV] = step.tol_x, step.tol_v
    fp[FP_VFLOOR] = step.v_floor if step.v_floor is not None else vs
    fp[FP_VMAX], fp[FP_XMAX], fp[FP_SIGETA] = step.v_max, step.x_max, math.sqrt(tp.D_eta / Ts)
    fp[FP_DT], fp[FP_STIFF], fp[FP_NOISELIN] = dt, step.stiff, step.noise_lin
    fp[FP_NSIG], fp[FP_LATNOISE], fp[FP_SECANT] = step.n_sigma, step.lat_noise, float(step.secant)
    fp[FP_AVG], fp[FP_TAUV] = (step.separation, choice.timescale("velocity")) if choice.averaging else (0, 0)
    fp[FP_SHIFT] = float(step.average)
    ip = np.zeros(N_IP, dtype=np.int64)
    ip[IP_SCHEME], ip[IP_MODEL], ip[IP_FRIC] = sch.code, model_code, law.code
    ip[IP_BASE], ip[IP_LEVELS], ip[IP_NSUB], ip[IP_SEED] = base, step.max_level, n_sub, seed
    ip[IP_FIRST] = int(first_path)

    v0 = design.v0
    if law.name == "paper" and model == "inertial" and not v0 > 0:
        raise DesignError("initial.v0", "the paper friction law needs v0 > 0")
    P = n_paths
    x = np.full(P, design.initial.x0)
    v = np.full(P, v0)
    status = np.zeros(P, dtype=np.int64)
    tfail = np.full(P, np.nan)
    counts = np.zeros((P, N_COUNTS), dtype=np.int64)
    ws, wi = workspace(P)
    out = np.empty((N_OUT, P, n_save))
    v_init = None
    if model == "overdamped":
        def v_init(u):
            return [slaved_velocity(xi, ui, law.code, fp) for xi, ui in zip(x, u, strict=True)]

    if cc is not None:
        params, n_state = entry.compiled_setup(design, Ts=Ts)
    else:
        ctrl = entry.python_controller(design, Ts=Ts, n_paths=n_paths)
    _apply_threads()
    note = compile_note(DRIVERS if cc is not None else (advance, advance_serial)) if progress_enabled(
        progress) else None
    if note:
        print(note, file=sys.stderr, flush=True)
    desc = f"simulate {controller}" + (" (Python controller, slow path)" if cc is None else "")
    bar = open_progress_bar(total=n_samples, desc=desc, enabled=progress, unit="sample")
    guard = RunGuard(label, n_samples, force=force, progress=progress)
    wall0 = time.perf_counter()
    if cc is not None:
        block = stride * max(1, -(-n_samples // (_BLOCKS * stride)))
        state = run_compiled(cc, params, n_state, x=x, v=v, status=status, tfail=tfail, counts=counts, fp=fp,
                             ip=ip, Ts=Ts, stride=stride, n_samples=n_samples, out=out, ws=ws, wi=wi,
                             block=block, v_init=v_init, bar=bar, guard=guard)
        report = cc.report(state, params) if cc.report is not None else {}
        info_extra = cc.info(design, Ts=Ts, **entry.kwargs) if cc.info is not None else {}
    else:
        report = _run_python(ctrl, x=x, v=v, status=status, tfail=tfail, counts=counts, fp=fp, ip=ip, Ts=Ts,
                             n_sub=n_sub, stride=stride, n_samples=n_samples, out=out, ws=ws, wi=wi,
                             v_init=v_init, bar=bar, guard=guard)
        info_extra = _python_info(ctrl)
    bar.close()
    wall = time.perf_counter() - wall0
    out = dict(zip(OUT_NAMES, out, strict=True))

    diag = {"steps": counts[:, 0], "splits": counts[:, 1], "unresolved": counts[:, 2],
            "lattice_frozen": counts[:, 3]}
    diag.update(report)
    info = {
        "design": design.name,
        "controller": controller,
        "model": model,
        "friction": friction,
        "scheme": scheme,
        "dt": dt,
        "Ts": Ts,
        "brownian_dt": bdt,
        "seed": seed,
        "t_end": n_samples * Ts,
        "n_paths": P,
        "first_path": int(first_path),
        "wall_time_s": wall,
        "step": step,
        "v_floor": fp[FP_VFLOOR],
        **choice.attrs(),
        "design_toml": design_to_toml(design),
    }
    info["controller_impl"] = "compiled" if cc is not None else "python"
    info.update(info_extra)
    ds = build_dataset(out, np.arange(n_save) * stride * Ts, vs, status, tfail, diag, info)
    return SimResult(ds)


def _resolve(controller, impl: str) -> tuple[ControllerEntry, CompiledController | None, str]:
    """``(entry, compiled or None, name)`` for the ``controller`` argument and ``controller_impl``.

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
        return entry, None, entry.name
    if entry.compiled is None:
        raise DesignError("controller_impl", f"controller {entry.name!r} has no compiled implementation")
    return entry, entry.compiled, entry.name


def _feedback(entry: ControllerEntry, cc: CompiledController | None, name: str) -> bool:
    """Whether the controller samples (for the step choice): the open loop is a ramp, not sampled."""
    if cc is not None:
        return cc.step is not None
    return name.split("(", 1)[0] != "open-loop"


def _run_python(ctrl: PythonController, *, x, v, status, tfail, counts, fp, ip, Ts, n_sub, stride, n_samples,
                out, ws, wi, v_init, bar, guard) -> dict:
    """The slow path: the kernel integrates each sample interval, the Python controller runs in between."""
    P = x.shape[0]
    fint = np.zeros(P)
    eta = np.zeros(P)
    u = np.asarray(ctrl.start(x.copy()), dtype=float)
    if v_init is not None:
        v[:] = v_init(u)
    kc = fp[FP_KC]

    def store(i: int, x_prev: np.ndarray) -> None:
        v_avg = v if i == 0 else (x - x_prev) / (stride * Ts)
        for q, arr in enumerate((x, v, v_avg, u, ctrl.xhat, kc * (u - x))):
            out[q, :, i] = arr

    store(0, x)
    step_size = max(1, n_samples // 200)
    x_prev = x.copy()
    u_rate = float(ctrl.u_rate)
    # a parallel launch costs ~10 us (much more on a loaded machine): only worth it for long calls
    work_per_call = P * n_sub * (1 if ctrl.feedback else stride)
    kernel = advance if (P >= 2 and work_per_call >= _PARALLEL_MIN_STEPS) else advance_serial
    if ctrl.feedback:
        for k in range(n_samples):
            kernel(x, v, status, tfail, counts, u, u_rate, k * n_sub, k, 1, fp, ip, fint, eta, ws, wi)
            u = np.asarray(ctrl.sample(Measurement(k + 1, (k + 1) * Ts, fint + eta, x.copy())), dtype=float)
            if (k + 1) % stride == 0:
                store((k + 1) // stride, x_prev)
                x_prev = x.copy()
            if (k + 1) % step_size == 0:
                bar.update(step_size)
            guard.tick(k + 1)
    else:
        for i in range(1, n_samples // stride + 1):
            k = (i - 1) * stride
            kernel(x, v, status, tfail, counts, u, u_rate, k * n_sub, k, stride, fp, ip, fint, eta, ws, wi)
            u = np.asarray(ctrl.sample(Measurement(k + stride, (k + stride) * Ts, fint + eta, x.copy())),
                           dtype=float)
            store(i, x_prev)
            x_prev = x.copy()
            bar.update(stride)
            guard.tick(k + stride)
    return ctrl.report()


def _python_info(ctrl: PythonController) -> dict:
    if not (isinstance(ctrl, SampledController) and isinstance(ctrl.est, PaperEstimator)):
        return {}
    feedforward = getattr(ctrl.law, "feedforward", True)
    return {"filter_dc_gain": ctrl.est.dc_gain,
            "loop_unique_for_all_inputs": loop_unique(ctrl.design, feedforward=feedforward)}
def _cost(design: Design, label: str, controller: str, n_paths: int, t_end: float, Ts: float, dt: float,
          save_every: float | None, *, feedback: bool = True) -> RunCost:
    """:func:`run_cost` of a run whose settings :func:`simulate` has resolved."""
    window = design.controller.T / Ts if controller.split("(", 1)[0] in WINDOW_CONTROLLERS else 0.0
    n = threads()
    travel = abs(design.initial.x0) + design.motion.v_star * t_end
    return run_cost(label=label, n_paths=n_paths, t_end=t_end, Ts=Ts, dt=dt,
                    stride=None if save_every is None else max(1.0, save_every / Ts), window_samples=window,
                    feedback=feedback and controller != "open-loop",
                    threads=n if n is not None else numba.config.NUMBA_NUM_THREADS,
                    lattice_periods=travel / design.true_plant().a)


def simulation_cost(
    design: Design,
    *,
    controller: str | None = None,
    t_end: float = 20.0,
    n_paths: int = 20,
    dt: float | None = None,
    Ts: float | None = None,
    save_every: float | None = None,
) -> RunCost:
    """Estimated cost of :func:`simulate` with these arguments (the pre-flight, ``nanofb.sim._preflight``).

    Defaults are resolved as :func:`simulate` resolves them; the arguments are
    not validated (``simulate`` does that). ``validate`` and ``reproduce`` sum
    the costs of their runs and pass the sum to ``check_cost``.
    """
    if controller is None:
        controller = design_controller(**design.controller.choice()).name
    Ts = float(Ts) if Ts is not None else design.controller.sample_period
    dt = float(dt) if dt is not None else default_dt(design, Ts)
    label = f"simulate {design.name} ({controller})"
    return _cost(design, label, controller, int(n_paths), float(t_end), Ts, dt,
                 None if save_every is None else float(save_every))
